-- wrk script: POST decide/batch on a model library with MODEL_BATCH (default 256)
-- observations of 8 numbers, one cached spec: the network runs once per request.
local library = os.getenv("MODEL_LIBRARY") or "mlp"
local items = tonumber(os.getenv("MODEL_BATCH") or "256")

local parts = {}
for i = 0, items - 1 do
  local obs = {}
  for j = 0, 7 do
    obs[#obs + 1] = string.format("%.4f", math.sin(i * 0.37 + j * 1.1))
  end
  parts[#parts + 1] = '{"observation": [' .. table.concat(obs, ", ") .. '], "discount": {"kind": "horizon", "steps": 20}}'
end

wrk.method = "POST"
wrk.path = "/v1/libraries/" .. library .. "/decide/batch"
wrk.headers["content-type"] = "application/json"
wrk.body = '{"requests": [' .. table.concat(parts, ", ") .. ']}'
