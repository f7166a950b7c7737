# Loads deploy/grafana/dashboards/*.json into Grafana at start
# (deploy/monitoring.yaml mounts them at /var/lib/grafana/dashboards).
apiVersion: 1
providers:
  - name: evoctf
    folder: evoctf
    type: file
    disableDeletion: true
    options:
      path: /var/lib/grafana/dashboards
