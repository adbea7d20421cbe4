# Two processes, two containers: the controller service and the plant simulator (docs/closed_loop.md),
# each from its own target of the Dockerfile (the controller image holds no simulator dependency).
#
#   docker compose build
#   docker compose run --rm controller pvdr api-key create --admin   # prints an admin token once
#   PVDR_TOKEN=<token> docker compose up simulator                   # summary JSON on its output
#   docker compose cp simulator:/results ./out/compose                 # minutes.parquet, summary.json, plots
#
# The controller's SQLite database (feeders, prices, plans, API keys) lives on the named volume
# `controller-data`, so it survives restarts and `docker compose down` (not `down -v`).
name: pvdr

services:
  controller:
    build:
      context: .
      target: controller
    image: pvdr-controller:latest
    command: ["pvdr", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      PVDR_DATABASE_URL: "sqlite:////data/pvdr.sqlite"
      PVDR_LOG_LEVEL: "INFO"
      PVDR_DEADLINE_DEFAULT_S: "30"
      PVDR_SOLVER_EXECUTOR: "thread"
      PVDR_SOLVER_WORKERS: "1"
    volumes:
      - controller-data:/data
    ports:
      - "127.0.0.1:8000:8000"
    # the image's HEALTHCHECK (Dockerfile) asks /healthz; depends_on below waits for it
    restart: unless-stopped

  simulator:
    build:
      context: .
      target: simulator
    image: pvdr-simulator:latest
    command:
      - "pvdr"
      - "simulate"
      - "--controller-url"
      - "http://controller:8000"
      - "--mode"
      - "mpc"
      - "--penetration"
      - "0.7"
      - "--start"
      - "2015-06-20"
      - "--days"
      - "7"
      - "--out"
      - "/results"
      - "--json"
    environment:
      # empty -> `pvdr simulate` stops with "needs --token (or PVDR_TOKEN)"; ":?" would block every compose command
      PVDR_TOKEN: "${PVDR_TOKEN:-}"
    volumes:
      - simulator-results:/results
    depends_on:
      controller:
        condition: service_healthy
    restart: "no"

volumes:
  controller-data:
  simulator-results:
