apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: coordinator
  namespace: evoctf
  labels:
    app.kubernetes.io/name: evoctf
    app.kubernetes.io/component: coordinator
spec:
  serviceName: coordinator-headless
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: evoctf
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: evoctf
        app.kubernetes.io/component: coordinator
      # Scraped by deploy/prometheus/kubernetes.yml: the coordinator's
      # /metrics is on its HTTP port.
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM: the coordinator stops serving and closes the database;
      # every acknowledged result is already committed.
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: coordinator
          image: evoctf
          imagePullPolicy: IfNotPresent
          command: ["coordinator"]
          env:
            - name: EVOCTF_DB
              value: /data/evoctf.db
            - name: EVOCTF_HTTP
              value: 0.0.0.0:8080
            - name: EVOCTF_GRPC
              value: 0.0.0.0:50051
            - name: EVOCTF_LOCAL_WORKERS
              value: "0"
            - name: EVOCTF_RUN_CONFIG
              value: /config/run.toml
            - name: EVOCTF_TOKEN
              valueFrom:
                secretKeyRef:
                  name: evoctf-token
                  key: token
            # Served beyond loopback, reads need a token: this one reads
            # /metrics only (deploy/prometheus/kubernetes.yml).
            - name: EVOCTF_SCRAPE_TOKEN
              valueFrom:
                secretKeyRef:
                  name: evoctf-token
                  key: scrape-token
                  # A Secret of an earlier release has no such key: the
                  # coordinator starts without a scrape token then.
                  optional: true
            - name: EVOCTF_LEASE_SECONDS
              valueFrom:
                configMapKeyRef:
                  name: evoctf-config
                  key: EVOCTF_LEASE_SECONDS
            - name: RUST_LOG
              valueFrom:
                configMapKeyRef:
                  name: evoctf-config
                  key: RUST_LOG
          ports:
            - name: http
              containerPort: 8080
            - name: grpc
              containerPort: 50051
          readinessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 10
            periodSeconds: 15
            failureThreshold: 4
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 2Gi
          volumeMounts:
            - name: data
              mountPath: /data
            - name: config
              mountPath: /config
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: evoctf-config
            items:
              - key: run.toml
                path: run.toml
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 5Gi
