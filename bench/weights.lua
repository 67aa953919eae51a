-- wrk script: POST /v1/weights for one grid of 64 factors (the default grid of a library,
-- H = 1024) and one spec: both the grid's factorisation and the coefficients stay cached.
local m = 64
local h = 1024
local g = {}
for j = 0, m - 1 do
  local s = math.exp(math.log(4.0) + (math.log(1 / (4 * h)) - math.log(4.0)) * j / (m - 1))
  g[#g + 1] = string.format("%.17g", math.exp(-s))
end
-- σ decreasing with j: γ increasing, as a grid must be.

wrk.method = "POST"
wrk.path = "/v1/weights"
wrk.headers["content-type"] = "application/json"
wrk.body = '{"gammas": [' .. table.concat(g, ", ") .. '], "discount": {"kind": "horizon", "steps": 20}, "precision": 1e-6}'
