# An OpenTelemetry Collector between evoctf and Jaeger (deploy/tracing.yaml
# for compose, deploy/k8s-tracing/ for Kubernetes): it takes OTLP over gRPC
# (4317) and HTTP (4318), batches, and sends on to Jaeger's OTLP port. Put
# another exporter here (Tempo, Honeycomb, a vendor's) to send the traces
# elsewhere: evoctf only speaks OTLP to the collector.
receivers:
  otlp:
    protocols:
      grpc:
        endpoint: 0.0.0.0:4317
      http:
        endpoint: 0.0.0.0:4318

processors:
  batch: {}

exporters:
  otlp/jaeger:
    endpoint: jaeger:4317
    tls:
      insecure: true

service:
  pipelines:
    traces:
      receivers: [otlp]
      processors: [batch]
      exporters: [otlp/jaeger]
