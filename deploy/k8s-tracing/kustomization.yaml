# Traces: the manifests of deploy/k8s with an OpenTelemetry Collector and
# Jaeger beside them, and the coordinator and workers exporting their spans
# to the collector over OTLP/gRPC:
#   kubectl apply -k deploy/k8s-tracing
#   kubectl -n evoctf port-forward svc/jaeger 16686   # the UI
# The collector's configuration is deploy/otel/collector.yaml's (a copy in
# collector.yaml here: kustomize reads no file outside this directory).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: evoctf
resources:
  - ../k8s
  - collector.yaml
  - jaeger.yaml
patches:
  - target:
      kind: StatefulSet
      name: coordinator
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value: {name: OTEL_EXPORTER_OTLP_ENDPOINT, value: "http://otel-collector:4317"}
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value: {name: OTEL_EXPORTER_OTLP_PROTOCOL, value: grpc}
  - target:
      kind: Deployment
      name: worker
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value: {name: OTEL_EXPORTER_OTLP_ENDPOINT, value: "http://otel-collector:4317"}
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value: {name: OTEL_EXPORTER_OTLP_PROTOCOL, value: grpc}
