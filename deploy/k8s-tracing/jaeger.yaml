# Jaeger (all in one: its collector, store in memory and UI) for
# deploy/k8s-tracing: OTLP from the collector on 4317, the UI on 16686
# (kubectl -n evoctf port-forward svc/jaeger 16686). Its store is in
# memory: a production cluster keeps traces in Jaeger's own storage or
# another backend, behind the same collector.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: jaeger
  namespace: evoctf
  labels:
    app.kubernetes.io/name: evoctf
    app.kubernetes.io/component: jaeger
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: evoctf
      app.kubernetes.io/component: jaeger
  template:
    metadata:
      labels:
        app.kubernetes.io/name: evoctf
        app.kubernetes.io/component: jaeger
    spec:
      containers:
        - name: jaeger
          image: jaegertracing/all-in-one:1.58.0
          env:
            - name: COLLECTOR_OTLP_ENABLED
              value: "true"
          ports:
            - name: otlp-grpc
              containerPort: 4317
            - name: ui
              containerPort: 16686
          resources:
            requests:
              cpu: 100m
              memory: 256Mi
            limits:
              memory: 1Gi
---
apiVersion: v1
kind: Service
metadata:
  name: jaeger
  namespace: evoctf
spec:
  selector:
    app.kubernetes.io/name: evoctf
    app.kubernetes.io/component: jaeger
  ports:
    - name: otlp-grpc
      port: 4317
      targetPort: otlp-grpc
    - name: ui
      port: 16686
      targetPort: ui
