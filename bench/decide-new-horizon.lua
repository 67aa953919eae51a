-- wrk script: POST decide with a horizon no earlier request used, so that every request
-- pays for new weights instead of a cache hit. Each thread takes the steps
-- thread + 1, thread + 1 + STRIDE, thread + 1 + 2·STRIDE, …, so threads never collide.
local library = os.getenv("FECHNER_LIBRARY") or "fig5"
local state = os.getenv("DECIDE_STATE") or "0,0"
local path = "/v1/libraries/" .. library .. "/decide"
local headers = { ["content-type"] = "application/json" }
local STRIDE = 1024 -- more than any thread count wrk is run with

local threads = 0
function setup(thread)
  thread:set("thread_index", threads)
  threads = threads + 1
end

local counter = 0
function request()
  local steps = (thread_index or 0) + 1 + counter * STRIDE
  counter = counter + 1
  local body = string.format('{"state": "%s", "discount": {"kind": "horizon", "steps": %d}}', state, steps)
  return wrk.format("POST", path, headers, body)
end
