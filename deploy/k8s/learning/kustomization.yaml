# Learning while serving on Kubernetes: the base Deployment (../) with every
# replica appending to, and applying, one NATS JetStream log (nats.yaml).
#
#   kubectl create secret generic fechner-learn --from-literal=token="$(openssl rand -hex 32)"
#   kubectl apply -k deploy/k8s/learning
#
# Replicas need no leader: each appends the transitions it receives and applies
# the whole stream in stream order, so the same version is the same library on
# every pod. Snapshots live in an emptyDir per pod; a new pod replays the stream.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../
  - nats.yaml
patches:
  - path: learn-patch.yaml
    target:
      kind: Deployment
      name: fechner
