# Turns learning on in the base Deployment: --learn, the token from the Secret
# fechner-learn, the log on the NATS Service, snapshots in /data (an emptyDir:
# a pod that starts replays the stream from its start, or from its snapshot).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: fechner
spec:
  template:
    spec:
      containers:
        - name: fechner
          env:
            - name: FECHNER_LEARN
              value: "true"
            - name: FECHNER_LEARN_TOKEN
              valueFrom:
                secretKeyRef:
                  name: fechner-learn
                  key: token
            - name: FECHNER_LOG
              value: nats://nats:4222
            - name: FECHNER_DATA_DIR
              value: /data
            # Every replica must publish at the same points of the log.
            - name: FECHNER_PUBLISH_EVERY
              value: "10000"
            - name: FECHNER_REWARD_BOUND
              value: "100"
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          emptyDir:
            sizeLimit: 1Gi
