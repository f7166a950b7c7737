# Grafana's data source for the traces panel of the evoctf dashboard: the
# Jaeger of deploy/tracing.yaml (uid evoctf-jaeger, which the panel names).
# Without the tracing overlay the panel says the source cannot be reached;
# the rest of the dashboard is Prometheus's.
apiVersion: 1
datasources:
  - name: Jaeger
    uid: evoctf-jaeger
    type: jaeger
    access: proxy
    url: http://jaeger:16686
