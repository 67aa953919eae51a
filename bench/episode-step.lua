-- wrk script: POST /v1/episodes/{id}/step round-robin over episodes created
-- beforehand (bench/load.sh creates them with curl and writes their ids, one a
-- line, to the file EPISODES names). Each wrk thread steps its own share of
-- the episodes, so no two threads advance one episode.
local file = os.getenv("EPISODES") or "episodes.txt"
local headers = { ["content-type"] = "application/json" }
local body = '{"state": "0,0"}'

local threads = 0
function setup(thread)
  thread:set("thread_index", threads)
  threads = threads + 1
end

local paths = {}
local next_path = 1
function init(args)
  local all = {}
  for line in io.lines(file) do
    if #line > 0 then all[#all + 1] = line end
  end
  local count = tonumber(os.getenv("WRK_THREADS") or "1")
  local me = thread_index or 0
  for i, id in ipairs(all) do
    if (i - 1) % count == me then
      paths[#paths + 1] = "/v1/episodes/" .. id .. "/step"
    end
  end
  if #paths == 0 then
    error("no episodes for thread " .. me .. " in " .. file)
  end
end

function request()
  local path = paths[next_path]
  next_path = next_path % #paths + 1
  return wrk.format("POST", path, headers, body)
end
