# Grafana's data source for the evoctf dashboard: the Prometheus of
# deploy/monitoring.yaml (uid evoctf-prometheus, which the dashboard names).
apiVersion: 1
datasources:
  - name: Prometheus
    uid: evoctf-prometheus
    type: prometheus
    access: proxy
    url: http://prometheus:9090
    isDefault: true
