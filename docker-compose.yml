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
#
# Profile `postgres`: the controller on PostgreSQL 15 (volume `postgres-data`), any number of replicas.
# `migrate` applies the migrations once; the replicas start after it and do not migrate themselves.
#
#   docker compose --profile postgres up -d --scale controller-pg=2 controller-pg   # host ports 8001-8004
#   docker compose --profile postgres run --rm controller-pg pvdr api-key create --admin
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

  postgres:
    image: postgres:15
    profiles: ["postgres"]
    environment:
      POSTGRES_USER: pvdr
      POSTGRES_PASSWORD: "${PVDR_POSTGRES_PASSWORD:-pvdr}"
      POSTGRES_DB: pvdr
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "pvdr", "-d", "pvdr"]
      interval: 5s
      timeout: 3s
      retries: 12
    restart: unless-stopped

  migrate:
    build:
      context: .
      target: controller
    image: pvdr-controller:latest
    profiles: ["postgres"]
    command: ["pvdr", "db", "upgrade"]
    environment:
      PVDR_DATABASE_URL: &postgres-url "postgresql+psycopg://pvdr:${PVDR_POSTGRES_PASSWORD:-pvdr}@postgres:5432/pvdr"
    depends_on:
      postgres:
        condition: service_healthy
    restart: "no"

  controller-pg:
    build:
      context: .
      target: controller
    image: pvdr-controller:latest
    profiles: ["postgres"]
    command: ["pvdr", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      PVDR_DATABASE_URL: *postgres-url
      PVDR_AUTO_MIGRATE: "false"
      PVDR_LOG_LEVEL: "INFO"
      PVDR_DEADLINE_DEFAULT_S: "30"
      PVDR_SOLVER_EXECUTOR: "thread"
      PVDR_SOLVER_WORKERS: "1"
    ports:
      - "127.0.0.1:8001-8004:8000"
    depends_on:
      migrate:
        condition: service_completed_successfully
    restart: unless-stopped

volumes:
  controller-data:
  simulator-results:
  postgres-data:
