# One stable address for the replicas. Decide, batch, timeline and rollout
# requests can go to any replica; episodes live in one replica's memory: see
# README, "Running at scale", for routing an episode's steps.
apiVersion: v1
kind: Service
metadata:
  name: fechner
  labels:
    app.kubernetes.io/name: fechner
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: fechner
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
