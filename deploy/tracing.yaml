# Traces beside the compose stack (deploy/compose.yaml): an OpenTelemetry
# Collector (deploy/otel/collector.yaml) and Jaeger, its UI on loopback
# port 16686:
#   docker compose -p evoctf -f deploy/compose.yaml -f deploy/tracing.yaml up --build
# (add -f deploy/monitoring.yaml for Grafana, whose dashboard lists the
# traces). The coordinator and every worker export their spans to the
# collector over OTLP/gRPC; evoctf exports nothing unless
# OTEL_EXPORTER_OTLP_ENDPOINT is set, as here. What can be set from the
# environment: EVOCTF_OTEL_COLLECTOR_IMAGE, EVOCTF_JAEGER_IMAGE,
# EVOCTF_JAEGER_PORT, and the OTEL_* variables of the env file (e.g.
# OTEL_TRACES_SAMPLER=parentbased_traceidratio with OTEL_TRACES_SAMPLER_ARG=0.1
# to keep a tenth of the traces).

services:
  coordinator:
    environment:
      OTEL_EXPORTER_OTLP_ENDPOINT: http://otel-collector:4317
      OTEL_EXPORTER_OTLP_PROTOCOL: grpc
    depends_on:
      - otel-collector

  worker:
    environment:
      OTEL_EXPORTER_OTLP_ENDPOINT: http://otel-collector:4317
      OTEL_EXPORTER_OTLP_PROTOCOL: grpc

  otel-collector:
    image: ${EVOCTF_OTEL_COLLECTOR_IMAGE:-otel/opentelemetry-collector:0.104.0}
    command: ["--config=/etc/otelcol/collector.yaml"]
    volumes:
      - ./otel/collector.yaml:/etc/otelcol/collector.yaml:ro
    expose:
      - "4317"
      - "4318"
    depends_on:
      - jaeger
    restart: unless-stopped

  jaeger:
    image: ${EVOCTF_JAEGER_IMAGE:-jaegertracing/all-in-one:1.58.0}
    environment:
      COLLECTOR_OTLP_ENABLED: "true"
    expose:
      - "4317"
      - "16686"
    ports:
      - "127.0.0.1:${EVOCTF_JAEGER_PORT:-16686}:16686"
    restart: unless-stopped
