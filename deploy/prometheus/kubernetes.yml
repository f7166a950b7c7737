# Prometheus for the Kubernetes manifests (deploy/k8s), run in the cluster:
# the coordinator's /metrics through its HTTP service, and every worker
# pod's /metrics on 9100, found through the headless service
# worker-metrics (its DNS name answers with each ready worker's address;
# no RBAC needed). The pods also carry the prometheus.io/scrape, /port
# and /path annotations, for a Prometheus that discovers pods itself.
# Checked by deploy/check.sh with `promtool check config`.
global:
  scrape_interval: 15s

scrape_configs:
  - job_name: evoctf-coordinator
    metrics_path: /metrics
    static_configs:
      - targets: ["coordinator-http.evoctf.svc:8080"]
    # The coordinator's reads are private (it is served beyond loopback):
    # the scrape token (the Secret evoctf-token's key scrape-token, mounted
    # as this file) reads /metrics only.
    authorization:
      type: Bearer
      credentials_file: /etc/prometheus/secrets/evoctf/scrape-token

  - job_name: evoctf-workers
    metrics_path: /metrics
    dns_sd_configs:
      - names: ["worker-metrics.evoctf.svc.cluster.local"]
        type: A
        port: 9100
        refresh_interval: 30s
