//! The Kubernetes manifests of `deploy/k8s` hang together: every resource is
//! listed in the kustomization, the Service and the HPA point at the
//! Deployment, the probes ask the routes that answer them, ports and the
//! listen address agree, and the pod runs as non-root on a read-only root
//! with its libraries on a read-only volume. (`deploy/check.sh` validates the
//! same files against the Kubernetes API schemas.)

use serde_yaml::Value;
use std::path::{Path, PathBuf};

fn k8s_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/k8s")
}

fn load(name: &str) -> Value {
    let path = k8s_dir().join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_yaml::from_str(&text).unwrap_or_else(|e| panic!("{name} does not parse: {e}"))
}

/// The value at `path` (keys separated by `.`, list indices as numbers).
fn at<'a>(v: &'a Value, path: &str) -> &'a Value {
    let mut cur = v;
    for key in path.split('.') {
        cur = match key.parse::<usize>() {
            Ok(i) => &cur[i],
            Err(_) => &cur[key],
        };
    }
    cur
}

fn text<'a>(v: &'a Value, path: &str) -> &'a str {
    at(v, path)
        .as_str()
        .unwrap_or_else(|| panic!("{path}: not a string in\n{v:?}"))
}

fn list<'a>(v: &'a Value, path: &str) -> &'a [Value] {
    at(v, path)
        .as_sequence()
        .map(Vec::as_slice)
        .unwrap_or_else(|| panic!("{path}: not a list"))
}

/// The resources of the directory: every YAML file but the kustomization.
fn resource_files() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(k8s_dir())
        .expect("deploy/k8s exists")
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.ends_with(".yaml") && n != "kustomization.yaml")
        .collect();
    names.sort();
    names
}

fn env<'a>(container: &'a Value, name: &str) -> &'a Value {
    list(container, "env")
        .iter()
        .find(|e| e["name"].as_str() == Some(name))
        .unwrap_or_else(|| panic!("no env {name}"))
}

fn deployment() -> Value {
    load("deployment.yaml")
}

fn serving_container(dep: &Value) -> &Value {
    let containers = list(dep, "spec.template.spec.containers");
    assert_eq!(containers.len(), 1, "one serving container");
    &containers[0]
}

/// A port reference (name or number) resolved against a container's ports.
fn resolve_port(container: &Value, port: &Value) -> u64 {
    let ports = list(container, "ports");
    let found = match port {
        Value::String(name) => ports.iter().find(|p| p["name"].as_str() == Some(name)),
        Value::Number(n) => ports
            .iter()
            .find(|p| p["containerPort"].as_u64() == n.as_u64()),
        _ => None,
    };
    found
        .and_then(|p| p["containerPort"].as_u64())
        .unwrap_or_else(|| panic!("port {port:?} is not a port of the container"))
}

/// Every file has apiVersion, kind and metadata.name, and the kustomization
/// lists exactly the resource files of the directory.
#[test]
fn every_resource_is_named_and_listed() {
    let files = resource_files();
    assert_eq!(files, ["deployment.yaml", "hpa.yaml", "service.yaml"]);
    for name in &files {
        let doc = load(name);
        for field in ["apiVersion", "kind", "metadata.name"] {
            assert!(
                at(&doc, field).as_str().is_some_and(|s| !s.is_empty()),
                "{name}: no {field}"
            );
        }
    }
    let kustomization = load("kustomization.yaml");
    assert_eq!(text(&kustomization, "kind"), "Kustomization");
    let mut listed: Vec<&str> = list(&kustomization, "resources")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    listed.sort_unstable();
    assert_eq!(listed, files);
}

/// The Deployment: its selector matches its pods, the probes ask `/readyz`
/// and `/healthz` on the serving port, the server listens on that port on
/// every interface, and requests and limits are set for every container.
#[test]
fn deployment_probes_ports_and_resources() {
    let dep = deployment();
    assert_eq!(text(&dep, "apiVersion"), "apps/v1");
    assert_eq!(text(&dep, "kind"), "Deployment");
    let selector = at(&dep, "spec.selector.matchLabels")
        .as_mapping()
        .expect("matchLabels");
    let labels = at(&dep, "spec.template.metadata.labels");
    assert!(!selector.is_empty());
    for (k, v) in selector {
        assert_eq!(&labels[k], v, "pod labels miss selector {k:?}");
    }

    let c = serving_container(&dep);
    let port = resolve_port(c, &Value::String("http".into()));
    assert_eq!(
        text(env(c, "FECHNER_ADDR"), "value"),
        format!("0.0.0.0:{port}")
    );
    for (probe, path) in [("readinessProbe", "/readyz"), ("livenessProbe", "/healthz")] {
        assert_eq!(text(c, &format!("{probe}.httpGet.path")), path, "{probe}");
        let probe_port = at(c, &format!("{probe}.httpGet.port"));
        assert_eq!(resolve_port(c, probe_port), port, "{probe} port");
    }

    let spec = at(&dep, "spec.template.spec");
    let init = spec["initContainers"]
        .as_sequence()
        .map(Vec::as_slice)
        .unwrap_or(&[]);
    for c in list(spec, "containers").iter().chain(init) {
        let name = text(c, "name");
        assert!(!text(c, "image").is_empty(), "{name}: no image");
        for kind in ["requests", "limits"] {
            for resource in ["cpu", "memory"] {
                let v = at(c, &format!("resources.{kind}.{resource}"));
                assert!(
                    v.as_str().is_some() || v.as_u64().is_some(),
                    "{name}: no resources.{kind}.{resource}"
                );
            }
        }
    }
}

/// The pod runs as non-root, every container on a read-only root without
/// privilege escalation; the libraries come from a volume mounted read-only
/// at `FECHNER_POLICIES`; the admin token comes from a Secret.
#[test]
fn deployment_is_locked_down() {
    let dep = deployment();
    let spec = at(&dep, "spec.template.spec");
    assert_eq!(
        at(spec, "securityContext.runAsNonRoot").as_bool(),
        Some(true)
    );
    assert!(at(spec, "securityContext.runAsUser")
        .as_u64()
        .is_some_and(|uid| uid > 0));
    let init = spec["initContainers"]
        .as_sequence()
        .map(Vec::as_slice)
        .unwrap_or(&[]);
    for c in list(spec, "containers").iter().chain(init) {
        let name = text(c, "name");
        let sc = &c["securityContext"];
        assert_eq!(sc["readOnlyRootFilesystem"].as_bool(), Some(true), "{name}");
        assert_eq!(
            sc["allowPrivilegeEscalation"].as_bool(),
            Some(false),
            "{name}"
        );
    }

    let c = serving_container(&dep);
    let policies = text(env(c, "FECHNER_POLICIES"), "value");
    let mount = list(c, "volumeMounts")
        .iter()
        .find(|m| m["mountPath"].as_str() == Some(policies))
        .unwrap_or_else(|| panic!("nothing mounted at FECHNER_POLICIES = {policies}"));
    assert_eq!(mount["readOnly"].as_bool(), Some(true));
    let volume = text(mount, "name");
    assert!(
        list(spec, "volumes")
            .iter()
            .any(|v| v["name"].as_str() == Some(volume)),
        "no volume {volume}"
    );

    let token = env(c, "FECHNER_ADMIN_TOKEN");
    assert!(at(token, "valueFrom.secretKeyRef.name").as_str().is_some());
    assert!(at(token, "valueFrom.secretKeyRef.key").as_str().is_some());
    assert!(token.get("value").is_none(), "no token in the manifest");
}

/// The Service selects the Deployment's pods and targets the serving port.
#[test]
fn service_targets_the_pods() {
    let dep = deployment();
    let svc = load("service.yaml");
    assert_eq!(text(&svc, "apiVersion"), "v1");
    assert_eq!(text(&svc, "kind"), "Service");
    let labels = at(&dep, "spec.template.metadata.labels");
    let selector = at(&svc, "spec.selector").as_mapping().expect("selector");
    assert!(!selector.is_empty());
    for (k, v) in selector {
        assert_eq!(&labels[k], v, "the Service selects no pod by {k:?}");
    }
    let c = serving_container(&dep);
    let serving = resolve_port(c, &Value::String("http".into()));
    let ports = list(&svc, "spec.ports");
    assert!(!ports.is_empty());
    for p in ports {
        assert_eq!(resolve_port(c, &p["targetPort"]), serving);
    }
}

/// The HPA (autoscaling/v2) scales the Deployment on CPU, between sane bounds,
/// and the Deployment requests CPU (utilization is measured against it).
#[test]
fn hpa_scales_the_deployment_on_cpu() {
    let dep = deployment();
    let hpa = load("hpa.yaml");
    assert_eq!(text(&hpa, "apiVersion"), "autoscaling/v2");
    assert_eq!(text(&hpa, "kind"), "HorizontalPodAutoscaler");
    assert_eq!(text(&hpa, "spec.scaleTargetRef.kind"), "Deployment");
    assert_eq!(
        text(&hpa, "spec.scaleTargetRef.apiVersion"),
        text(&dep, "apiVersion")
    );
    assert_eq!(
        text(&hpa, "spec.scaleTargetRef.name"),
        text(&dep, "metadata.name")
    );
    let min = at(&hpa, "spec.minReplicas").as_u64().unwrap_or(1);
    let max = at(&hpa, "spec.maxReplicas").as_u64().expect("maxReplicas");
    assert!(1 <= min && min <= max, "replicas {min}..{max}");
    let cpu = list(&hpa, "spec.metrics")
        .iter()
        .find(|m| {
            m["type"].as_str() == Some("Resource") && at(m, "resource.name").as_str() == Some("cpu")
        })
        .expect("a CPU metric");
    assert_eq!(text(cpu, "resource.target.type"), "Utilization");
    assert!(at(cpu, "resource.target.averageUtilization")
        .as_u64()
        .is_some_and(|u| (1..=100).contains(&u)));
    assert!(at(serving_container(&dep), "resources.requests.cpu")
        .as_str()
        .is_some());
}
