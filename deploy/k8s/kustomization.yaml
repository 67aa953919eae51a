# kubectl apply -k deploy/k8s
# Set the image with: kustomize edit set image fechner=REGISTRY/fechner:TAG
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: fechner
resources:
  - deployment.yaml
  - service.yaml
  - hpa.yaml
images:
  - name: fechner
    newTag: latest
