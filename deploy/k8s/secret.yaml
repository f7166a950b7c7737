# The shared token. Replace before applying (or generate it with
# `kubectl create secret generic evoctf-token --from-literal=token=...`).
apiVersion: v1
kind: Secret
metadata:
  name: evoctf-token
  namespace: evoctf
type: Opaque
stringData:
  token: change-me-to-a-long-random-string
