# The shared token, and the scrape token. Replace both before applying (or
# generate them with `kubectl create secret generic evoctf-token
# --from-literal=token=... --from-literal=scrape-token=...`).
apiVersion: v1
kind: Secret
metadata:
  name: evoctf-token
  namespace: evoctf
type: Opaque
stringData:
  token: change-me-to-a-long-random-string
  # Reads /metrics only (the coordinator's reads are private: it is served
  # beyond loopback). Mount this key as a file for Prometheus
  # (deploy/prometheus/kubernetes.yml, credentials_file).
  scrape-token: change-me-to-another-long-random-string
