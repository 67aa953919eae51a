# fechner serve behind a Service, scaled by the HPA (hpa.yaml).
#
# Libraries: the image carries them (policies/, copied in by the Dockerfile). An
# init container copies them into an emptyDir, which the server mounts read-only
# at /libraries. A ConfigMap would be simpler but caps a library directory at
# 1 MiB (the shipped fig5.json alone is 1.6 MB); a ReadOnlyMany PVC suits
# libraries that change without a new image (see README, "Running at scale").
# To ship other libraries, build an image FROM the fechner image with them in
# /srv/fechner/policies, or point the init container at any image that holds them.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: fechner
  labels:
    app.kubernetes.io/name: fechner
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: fechner
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: fechner
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false
      # In-flight requests finish on SIGTERM; give them time.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      initContainers:
        - name: libraries
          image: fechner:latest
          imagePullPolicy: IfNotPresent
          command: ["cp", "-R", "/srv/fechner/policies/.", "/libraries/"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          resources:
            requests:
              cpu: 50m
              memory: 32Mi
            limits:
              cpu: 500m
              memory: 64Mi
          volumeMounts:
            - name: libraries
              mountPath: /libraries
      containers:
        - name: fechner
          image: fechner:latest
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          env:
            - name: FECHNER_ADDR
              value: "0.0.0.0:8080"
            - name: FECHNER_POLICIES
              value: /libraries
            - name: FECHNER_LOG_FORMAT
              value: json
            - name: RUST_LOG
              value: info
            # Optional: without the Secret the admin route is disabled (404).
            # kubectl create secret generic fechner-admin --from-literal=token="$(openssl rand -hex 32)"
            - name: FECHNER_ADMIN_TOKEN
              valueFrom:
                secretKeyRef:
                  name: fechner-admin
                  key: token
                  optional: true
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 5
            periodSeconds: 10
            failureThreshold: 3
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            failureThreshold: 30
          resources:
            requests:
              cpu: 250m
              memory: 128Mi
            limits:
              cpu: "1"
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: libraries
              mountPath: /libraries
              readOnly: true
      volumes:
        - name: libraries
          emptyDir:
            sizeLimit: 256Mi
