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
          resources:
            requests:
              cpu: "2"
              memory: 128Mi
            limits:
              cpu: "2"
              memory: 512Mi
