# pvdr: two images from one file, each installed from its lock file (requirements/*.lock).
#
#   docker build --target controller -t pvdr-controller .   # `pvdr serve`: MILP core + HTTP API only
#   docker build --target simulator  -t pvdr-simulator  .   # `pvdr simulate`, `reproduce`, `feeder-report`
#
# Each target's virtual environment is built in its own builder stage and copied into a fresh
# python:3.11-slim, so no compiler cache, pip or build tool ships in the runtime image.

ARG PYTHON_IMAGE=python:3.11-slim

FROM ${PYTHON_IMAGE} AS base
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    PATH=/opt/venv/bin:$PATH

# ---- the package sources, shared by both builders ----
FROM base AS source
COPY pyproject.toml README.md /src/
COPY controller /src/controller
COPY api /src/api
COPY plant_sim /src/plant_sim
COPY pvdr /src/pvdr

# ---- builders: locked dependencies first (a layer that survives code edits), then the package ----
FROM base AS build-controller
COPY requirements/controller.lock /tmp/
RUN python -m venv /opt/venv && pip install --require-hashes -r /tmp/controller.lock
COPY --from=source /src /src
# The wheel holds every package; the controller image leaves the simulator's code out along with
# its dependencies, and the package tests of the numerical libraries.
RUN pip install --no-deps /src \
    && rm -rf /opt/venv/lib/python3.11/site-packages/plant_sim \
    && find /opt/venv/lib/python3.11/site-packages -depth -type d -name tests -path "*/scipy/*" -exec rm -rf {} + \
    && find /opt/venv/lib/python3.11/site-packages -depth -type d -name tests -path "*/numpy/*" -exec rm -rf {} + \
    && pip uninstall -y pip setuptools

FROM base AS build-simulator
COPY requirements/simulator.lock /tmp/
RUN python -m venv /opt/venv && pip install --require-hashes -r /tmp/simulator.lock
COPY --from=source /src /src
RUN pip install --no-deps /src && pip uninstall -y pip setuptools

# ---- runtime images ----
FROM base AS runtime
RUN useradd --create-home --uid 1000 pvdr && mkdir -p /data /results && chown pvdr:pvdr /data /results
WORKDIR /home/pvdr

FROM runtime AS simulator
COPY --from=build-simulator /opt/venv /opt/venv
USER pvdr
# The simulator runs as a job, not a server: healthy while its Python and the package import.
HEALTHCHECK --interval=30s --timeout=10s --start-period=10s --retries=3 \
    CMD ["python", "-c", "import plant_sim.loop.closed_loop"]
CMD ["pvdr", "--help"]

FROM runtime AS controller
COPY --from=build-controller /opt/venv /opt/venv
USER pvdr
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=5s --start-period=15s --retries=6 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3).status == 200 else 1)"]
CMD ["pvdr", "serve", "--host", "0.0.0.0", "--port", "8000"]
