# Prometheus for the compose stack (deploy/compose.yaml): the coordinator's
# /metrics on its HTTP port, and every worker replica's /metrics on 9100,
# found through the stack's DNS (the service name `worker` answers with
# every replica's address). Run Prometheus on the stack's network, e.g.
#   docker run --network evoctf_default -v $PWD/deploy/prometheus:/etc/prometheus prom/prometheus \
#     --config.file=/etc/prometheus/compose.yml
# Checked by deploy/check.sh with `promtool check config`.
global:
  scrape_interval: 15s

scrape_configs:
  - job_name: evoctf-coordinator
    metrics_path: /metrics
    static_configs:
      - targets: ["coordinator:8080"]
    # The coordinator's reads are private in the stack (it is served on
    # 0.0.0.0): the scrape token (EVOCTF_SCRAPE_TOKEN of evoctf.env, which
    # deploy/monitoring.yaml writes to this file as Prometheus starts)
    # reads /metrics only.
    authorization:
      type: Bearer
      credentials_file: /prometheus/scrape-token

  - job_name: evoctf-workers
    metrics_path: /metrics
    dns_sd_configs:
      - names: ["worker"]
        type: A
        port: 9100
        refresh_interval: 30s
