# pvdr: one image for both services of docker-compose.yml (controller: `pvdr serve`, simulator: `pvdr simulate`).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app
COPY pyproject.toml README.md ./
COPY controller ./controller
COPY api ./api
COPY plant_sim ./plant_sim
COPY pvdr ./pvdr
RUN pip install . && useradd --create-home --uid 1000 pvdr && mkdir -p /data /results \
    && chown pvdr:pvdr /data /results

USER pvdr
WORKDIR /home/pvdr
EXPOSE 8000
CMD ["pvdr", "--help"]
