-- wrk script: POST decide on a model library with one observation (the MLP of
-- tests/data/models: observation 8 -> 64 -> 64 -> 4x32), the spec's weights cached.
local library = os.getenv("MODEL_LIBRARY") or "mlp"

wrk.method = "POST"
wrk.path = "/v1/libraries/" .. library .. "/decide"
wrk.headers["content-type"] = "application/json"
wrk.body = '{"observation": [0.1, -0.2, 0.3, 0.05, -0.4, 0.25, 0.0, 0.6], "discount": {"kind": "horizon", "steps": 20}}'
