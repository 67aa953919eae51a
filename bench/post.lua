-- wrk script: POST the same JSON body every time. The path is WRK_PATH, the body
-- WRK_BODY (bench/floor.sh sets both: fechner's decide and the anchor's).
wrk.method = "POST"
wrk.path = os.getenv("WRK_PATH") or "/"
wrk.headers["content-type"] = "application/json"
wrk.body = os.getenv("WRK_BODY") or "{}"
