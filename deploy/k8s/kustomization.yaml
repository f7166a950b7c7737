apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: evoctf
resources:
  - namespace.yaml
  - secret.yaml
  - configmap.yaml
  - coordinator.yaml
  - services.yaml
  - workers.yaml
  - hpa.yaml
images:
  - name: evoctf
    newName: evoctf
    newTag: latest
