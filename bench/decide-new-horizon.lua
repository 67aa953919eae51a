-- wrk script: POST decide with a new horizon on every request, as an agent with a
-- deadline sends, its remaining steps. bench/load.sh runs it against a server whose
-- weight cache is off, so that every request pays for new weights. The steps run over
-- 1..HORIZON_SPAN (bench/load.sh: twice the library's H; past that the weights cost
-- next to nothing), each thread starting at another offset.
local library = os.getenv("FECHNER_LIBRARY") or "fig5"
local state = os.getenv("DECIDE_STATE") or "0,0"
local span = tonumber(os.getenv("HORIZON_SPAN") or "512")
local path = "/v1/libraries/" .. library .. "/decide"
local headers = { ["content-type"] = "application/json" }

local threads = 0
function setup(thread)
  thread:set("thread_index", threads)
  threads = threads + 1
end

local counter = 0
function request()
  local steps = ((thread_index or 0) * 97 + counter) % span + 1
  counter = counter + 1
  local body = string.format('{"state": "%s", "discount": {"kind": "horizon", "steps": %d}}', state, steps)
  return wrk.format("POST", path, headers, body)
end
