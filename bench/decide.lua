-- wrk script: POST the same decide request every time (the (spec, k) weights stay cached).
-- The library is FECHNER_LIBRARY (default fig5).
local library = os.getenv("FECHNER_LIBRARY") or "fig5"

wrk.method = "POST"
wrk.path = "/v1/libraries/" .. library .. "/decide"
wrk.headers["content-type"] = "application/json"
wrk.body = '{"state": "0,0", "discount": {"kind": "horizon", "steps": 20}}'
