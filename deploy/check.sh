#!/usr/bin/env bash
# Validates the manifests of deploy/k8s against the Kubernetes API schemas,
# offline: kubernetes-validate (PyPI) bundles the schemas of every release it
# supports. --strict refuses unknown fields, so a misspelt probe or limit fails
# here instead of being dropped by the API server. The checks that tie the
# manifests together (names, labels, ports, probe paths) are tests/deploy.rs.
#
#   bash deploy/check.sh
set -euo pipefail
cd "$(dirname "$0")/k8s"

if ! python3 -c 'import kubernetes_validate' 2>/dev/null; then
  python3 -m pip install --quiet --disable-pip-version-check "kubernetes-validate==1.37.0"
fi

# The oldest and the newest release bundled.
for version in 1.25.0 1.37.0; do
  python3 -m kubernetes_validate --strict --quiet --kubernetes-version "$version" \
    deployment.yaml service.yaml hpa.yaml learning/nats.yaml
  echo "deploy/k8s: valid against Kubernetes $version"
done
