-- wrk script: POST decide/batch with BATCH_ITEMS (default 1000) requests, each
-- at another state (indices 0..BATCH_STATES−1, cycling) and one cached spec:
-- the throughput of policy evaluation once the weights are known.
local library = os.getenv("FECHNER_LIBRARY") or "fig5"
local items = tonumber(os.getenv("BATCH_ITEMS") or "1000")
local states = tonumber(os.getenv("BATCH_STATES") or "150")

local parts = {}
for i = 0, items - 1 do
  parts[#parts + 1] = string.format('{"state": %d, "discount": {"kind": "horizon", "steps": 20}}', i % states)
end

wrk.method = "POST"
wrk.path = "/v1/libraries/" .. library .. "/decide/batch"
wrk.headers["content-type"] = "application/json"
wrk.body = '{"requests": [' .. table.concat(parts, ", ") .. ']}'
