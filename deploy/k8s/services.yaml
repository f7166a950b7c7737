# Workers find the coordinator as coordinator.evoctf.svc (gRPC); the
# dashboard and REST API are on coordinator-http.
apiVersion: v1
kind: Service
metadata:
  name: coordinator
  namespace: evoctf
spec:
  selector:
    app.kubernetes.io/name: evoctf
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
---
apiVersion: v1
kind: Service
metadata:
  name: coordinator-http
  namespace: evoctf
spec:
  selector:
    app.kubernetes.io/name: evoctf
    app.kubernetes.io/component: coordinator
  ports:
    - name: http
      port: 8080
      targetPort: http
---
# The StatefulSet's governing service.
apiVersion: v1
kind: Service
metadata:
  name: coordinator-headless
  namespace: evoctf
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: evoctf
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
---
# Every worker pod's /metrics: a headless service, so its DNS name answers
# with each ready worker's address (deploy/prometheus/kubernetes.yml).
apiVersion: v1
kind: Service
metadata:
  name: worker-metrics
  namespace: evoctf
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: evoctf
    app.kubernetes.io/component: worker
  ports:
    - name: metrics
      port: 9100
      targetPort: metrics
