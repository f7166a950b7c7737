# The OpenTelemetry Collector of deploy/k8s-tracing: OTLP in (gRPC 4317,
# HTTP 4318), on to Jaeger. Its configuration is deploy/otel/collector.yaml's.
apiVersion: v1
kind: ConfigMap
metadata:
  name: otel-collector
  namespace: evoctf
data:
  collector.yaml: |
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
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: otel-collector
  namespace: evoctf
  labels:
    app.kubernetes.io/name: evoctf
    app.kubernetes.io/component: otel-collector
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: evoctf
      app.kubernetes.io/component: otel-collector
  template:
    metadata:
      labels:
        app.kubernetes.io/name: evoctf
        app.kubernetes.io/component: otel-collector
    spec:
      containers:
        - name: otel-collector
          image: otel/opentelemetry-collector:0.104.0
          args: ["--config=/etc/otelcol/collector.yaml"]
          ports:
            - name: otlp-grpc
              containerPort: 4317
            - name: otlp-http
              containerPort: 4318
          resources:
            requests:
              cpu: 100m
              memory: 128Mi
            limits:
              memory: 512Mi
          volumeMounts:
            - name: config
              mountPath: /etc/otelcol
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: otel-collector
---
apiVersion: v1
kind: Service
metadata:
  name: otel-collector
  namespace: evoctf
spec:
  selector:
    app.kubernetes.io/name: evoctf
    app.kubernetes.io/component: otel-collector
  ports:
    - name: otlp-grpc
      port: 4317
      targetPort: otlp-grpc
    - name: otlp-http
      port: 4318
      targetPort: otlp-http
