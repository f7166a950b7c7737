apiVersion: v1
kind: ConfigMap
metadata:
  name: evoctf-config
  namespace: evoctf
data:
  # The run started when the database holds no run of this name.
  run.toml: |
    name = "paper"
    seed = 1
    population = 20
    generations = 500
    world = "fig6"

    [game]
    engine = 1  # the paper run's engine, as the coordinator's default run
  EVOCTF_LEASE_SECONDS: "30"
  RUST_LOG: "info,sqlx=warn"
