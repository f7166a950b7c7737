#!/usr/bin/env bash
# Offline checks of the deployment files (run by .ci/run). What they prove:
# the Kubernetes manifests are valid against the Kubernetes API schemas, the
# kustomization renders, the compose file is a valid Compose file, and the
# Prometheus scrape configurations are valid Prometheus configurations. That
# the image builds and the compose stack runs is proven by running it, in
# tests/containers.rs; no cluster is available here for the manifests.
set -euo pipefail
cd "$(dirname "$0")"

echo "== Kubernetes manifests (kubernetes-validate --strict)"
manifests=$(ls k8s/*.yaml | grep -v kustomization.yaml)
kubernetes-validate --strict $manifests

if command -v kubectl > /dev/null; then
  echo "== kustomize build (kubectl kustomize)"
  kubectl kustomize k8s > /tmp/evoctf-kustomized.yaml
  kubernetes-validate --strict /tmp/evoctf-kustomized.yaml
else
  echo "== kustomize build: SKIPPED (kubectl not installed)"
fi

echo "== the tracing overlay's manifests (kubernetes-validate --strict)"
kubernetes-validate --strict k8s-tracing/collector.yaml k8s-tracing/jaeger.yaml
if command -v kubectl > /dev/null; then
  kubectl kustomize k8s-tracing > /tmp/evoctf-tracing-kustomized.yaml
  kubernetes-validate --strict /tmp/evoctf-tracing-kustomized.yaml
fi
# The collector's configuration in the ConfigMap is deploy/otel/collector.yaml's.
python3 - <<'PY'
import pathlib, re
config = pathlib.Path("otel/collector.yaml").read_text()
manifest = pathlib.Path("k8s-tracing/collector.yaml").read_text()
block = manifest.split("  collector.yaml: |\n", 1)[1].split("\n---", 1)[0]
embedded = "\n".join(l[4:] for l in block.splitlines()) + "\n"
assert embedded == config, "k8s-tracing/collector.yaml's ConfigMap differs from otel/collector.yaml"
print("k8s-tracing/collector.yaml: the collector's configuration is otel/collector.yaml's")
PY

echo "== Prometheus scrape configurations (promtool check config)"
# --syntax-only: the scrape token's file exists only where Prometheus runs
# (written at its start in compose, a mounted Secret in Kubernetes).
for config in prometheus/*.yml; do
  promtool check config --syntax-only "$config"
  grep -q "credentials_file:" "$config" || {
    echo "$config: the coordinator's job has no scrape token (its reads are private)"
    exit 1
  }
done

echo "== compose file (docker-compose config)"
tmp_env=$(mktemp)
cp evoctf.env.example "$tmp_env"
cleanup() { rm -f evoctf.env "$tmp_env"; }
trap cleanup EXIT
cp "$tmp_env" evoctf.env
docker-compose -f compose.yaml config -q
echo "== compose file with monitoring (docker-compose config)"
docker-compose -f compose.yaml -f monitoring.yaml config -q
echo "== compose file with tracing (docker-compose config)"
docker-compose -f compose.yaml -f tracing.yaml config > /tmp/evoctf-tracing.yaml
grep -q "OTEL_EXPORTER_OTLP_ENDPOINT: http://otel-collector:4317" /tmp/evoctf-tracing.yaml
echo "== compose file with TLS (docker-compose config): what each service is given"
docker-compose -f compose.yaml -f tls.yaml config > /tmp/evoctf-tls.yaml
# With PyYAML (Debian's docker-compose brings it), each service's own;
# without it, the resolved file's text.
python3 - /tmp/evoctf-tls.yaml <<'PY'
import sys
try:
    import yaml
except ImportError:
    text = open(sys.argv[1]).read()
    for want in ("EVOCTF_COORDINATOR: https://coordinator:50051", "EVOCTF_TLS_CA: /certs/ca.pem",
                 "EVOCTF_TLS_CERT: /certs/server.pem", "EVOCTF_TLS_KEY: /certs/server.key"):
        assert want in text, want
    assert text.count(":/certs:ro") + text.count("target: /certs") >= 2, text
    print("tls.yaml: the workers dial https:// with the CA, the coordinator serves the certificate (text)")
    sys.exit(0)
services = yaml.safe_load(open(sys.argv[1]))["services"]
def env(name):
    e = services[name]["environment"]
    return e if isinstance(e, dict) else dict(x.split("=", 1) for x in e)
def mounts_certs(name):
    for m in services[name]["volumes"]:
        if isinstance(m, str):
            parts = m.split(":")
            if parts[1:] == ["/certs", "ro"]:
                return True
        elif m["target"] == "/certs" and m.get("read_only"):
            return True
    return False
c, w = env("coordinator"), env("worker")
assert c["EVOCTF_TLS_CERT"] == "/certs/server.pem" and c["EVOCTF_TLS_KEY"] == "/certs/server.key", c
assert w["EVOCTF_COORDINATOR"] == "https://coordinator:50051", w
assert w["EVOCTF_TLS_CA"] == "/certs/ca.pem", w
assert mounts_certs("coordinator") and mounts_certs("worker"), services
print("tls.yaml: the workers dial https:// with the CA, the coordinator serves the certificate")
PY

echo "== Grafana provisioning and dashboard (they parse)"
python3 - <<'PY'
import json, pathlib
dash = json.loads(pathlib.Path("grafana/dashboards/evoctf.json").read_text())
assert dash["uid"] == "evoctf" and dash["panels"], "a dashboard with panels"
for p in dash["panels"]:
    assert p["targets"], p["title"]
    for t in p["targets"]:
        if t["datasource"]["type"] == "jaeger":
            assert t["datasource"]["uid"] == "evoctf-jaeger" and t["queryType"] == "search", p["title"]
        else:
            assert t["datasource"]["uid"] == "evoctf-prometheus" and t["expr"], p["title"]
assert any(t["datasource"]["type"] == "jaeger" for p in dash["panels"] for t in p["targets"]), "a traces panel"
print(f"grafana/dashboards/evoctf.json: {len(dash['panels'])} panels")
try:
    import yaml
except ImportError:
    yaml = None
for f in pathlib.Path("grafana/provisioning").rglob("*.yml"):
    if yaml:
        doc = yaml.safe_load(f.read_text())
        assert doc["apiVersion"] == 1, f
    print(f"{f}: {'parses' if yaml else 'not parsed (no PyYAML)'}")
PY
echo "deploy checks passed"
