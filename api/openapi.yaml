openapi: 3.1.0
info:
  title: fechner decision service
  version: 0.1.0
paths: {}
