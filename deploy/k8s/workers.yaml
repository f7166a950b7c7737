apiVersion: apps/v1
kind: Deployment
metadata:
  name: worker
  namespace: evoctf
  labels:
    app.kubernetes.io/name: evoctf
    app.kubernetes.io/component: worker
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: evoctf
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: evoctf
        app.kubernetes.io/component: worker
      # Scraped by deploy/prometheus/kubernetes.yml (or any Prometheus that
      # follows these annotations).
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9100"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM: a worker finishes and reports the batch in hand (a batch is
      # seconds of work), then exits.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: worker
          image: evoctf
          imagePullPolicy: IfNotPresent
          command: ["worker"]
          env:
            - name: EVOCTF_COORDINATOR
              value: http://coordinator.evoctf.svc:50051
            - name: EVOCTF_THREADS
              value: "2"
            # The worker's own /metrics (games by winner, game seconds,
            # leases, reconnects, build info).
            - name: EVOCTF_WORKER_METRICS
              value: 0.0.0.0:9100
            - name: EVOCTF_TOKEN
              valueFrom:
                secretKeyRef:
                  name: evoctf-token
                  key: token
            - name: RUST_LOG
              valueFrom:
                configMapKeyRef:
                  name: evoctf-config
                  key: RUST_LOG
          ports:
            - name: metrics
              containerPort: 9100
          resources:
            requests:
              cpu: "2"
              memory: 128Mi
            limits:
              cpu: "2"
              memory: 512Mi
