# Prometheus and Grafana beside the compose stack (deploy/compose.yaml):
#   docker compose -p evoctf -f deploy/compose.yaml -f deploy/monitoring.yaml up --build
# Prometheus scrapes the coordinator and every worker replica
# (deploy/prometheus/compose.yml); Grafana, on loopback port 3000, has the
# evoctf dashboard (deploy/grafana/dashboards/evoctf.json) provisioned.
# What can be set from the environment: EVOCTF_PROMETHEUS_IMAGE,
# EVOCTF_GRAFANA_IMAGE, EVOCTF_GRAFANA_PORT.

services:
  prometheus:
    image: ${EVOCTF_PROMETHEUS_IMAGE:-prom/prometheus:v2.53.0}
    # The scrape token (EVOCTF_SCRAPE_TOKEN of the env file) goes into the
    # file deploy/prometheus/compose.yml reads it from; of the env file
    # Prometheus keeps nothing else.
    env_file: ${EVOCTF_ENV_FILE:-evoctf.env}
    entrypoint:
      - /bin/sh
      - -c
      - >-
        printf %s "$$EVOCTF_SCRAPE_TOKEN" > /prometheus/scrape-token &&
        exec env -i /bin/prometheus --config.file=/etc/prometheus/compose.yml
        --storage.tsdb.path=/prometheus
    volumes:
      - ./prometheus:/etc/prometheus:ro
    depends_on:
      - coordinator
    restart: unless-stopped

  grafana:
    image: ${EVOCTF_GRAFANA_IMAGE:-grafana/grafana:11.1.0}
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
    ports:
      - "127.0.0.1:${EVOCTF_GRAFANA_PORT:-3000}:3000"
    depends_on:
      - prometheus
    restart: unless-stopped
