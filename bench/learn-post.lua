-- POST one batch of transitions again and again: the body is the file $LEARN_BODY,
-- the learn token $LEARN_TOKEN (bench/learn.sh sets both).
local f = assert(io.open(os.getenv("LEARN_BODY"), "rb"))
local body = f:read("*a")
f:close()
wrk.method = "POST"
wrk.body = body
wrk.headers["content-type"] = "application/json"
wrk.headers["authorization"] = "Bearer " .. os.getenv("LEARN_TOKEN")
wrk.path = "/v1/libraries/" .. os.getenv("FECHNER_LIBRARY") .. "/transitions"
