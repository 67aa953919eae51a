# Scales on CPU: decisions are CPU-bound (a weighted sum per policy; weights
# cached per spec and k), so CPU tracks load.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: fechner
  labels:
    app.kubernetes.io/name: fechner
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: fechner
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
