-- wrk script: POST the same decide request every time (the (spec, k) weights stay cached).
-- The library is FECHNER_LIBRARY (default fig5), the state DECIDE_STATE (default "0,0").
local library = os.getenv("FECHNER_LIBRARY") or "fig5"
local state = os.getenv("DECIDE_STATE") or "0,0"

wrk.method = "POST"
wrk.path = "/v1/libraries/" .. library .. "/decide"
wrk.headers["content-type"] = "application/json"
wrk.body = string.format('{"state": "%s", "discount": {"kind": "horizon", "steps": 20}}', state)
