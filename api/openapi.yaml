openapi: 3.1.0
jsonSchemaDialect: https://json-schema.org/draft/2020-12/schema
info:
  title: fechner
  version: 0.1.0
  summary: Decisions under any discount function, from a library of pre-evaluated policies.
  description: |
    A policy library holds, for every policy and state, the values of the policy for a
    spectrum of discount factors (and, for exact libraries, the timeline of expected reward).
    A client sends a state and a discount spec and receives the policy of largest value at
    that state under that spec, and its action. The spec may change on every call.

    Defaults and limits:

    - `k` (the Post order of the inversion): the library's `default_k` when omitted;
      an integer from 1 to the library's `max_k` (at most 1000), or `"exact"` on libraries
      with exact timelines.
    - Timeline `points`: 64 by default, from 2 to 4096.
    - Request bodies: at most 1 MiB, 16 MiB for `/decide/batch` (413 beyond).
    - A batch holds at most 10 000 requests (422 beyond).
    - Requests in flight: at most 1024 by default (`--max-concurrent-requests`); past it a
      request is refused at once with 503 and `Retry-After`. The probes and this document
      are exempt.
    - Open episodes: the maximum number and the idle timeout after which an episode is
      forgotten are configurable, see README.

    Errors are RFC 9457 problem details (`application/problem+json`). Every response carries
    an `x-request-id` header: the client's own, if the request had one.

    The maths and formats behind these operations (discount specs, the order k, libraries, MDP
    documents, how episodes shift a spec) are in the repository's `docs/reference.md`.
  license:
    name: MIT OR Apache-2.0
    identifier: MIT OR Apache-2.0
servers:
  - url: http://127.0.0.1:8080
    description: a local `fechner serve`
tags:
  - name: health
    description: Liveness, readiness and metrics.
  - name: libraries
    description: The policy libraries being served.
  - name: decisions
    description: One decision, or many, for a state and a discount spec.
  - name: heads
    description: Value heads sent inline (no library needed) - the coefficients, and decisions among rows of heads.
  - name: episodes
    description: Server-side episodes that shift the spec with time (Algorithm 1).
  - name: rollouts
    description: Whole episodes run inside the server on a library's model.
  - name: learning
    description: Transitions for libraries that learn while serving (`fechner serve --learn`).
  - name: admin
    description: Operations that need the admin token.
  - name: web
    description: A page for people, built on this API alone.

paths:
  /:
    parameters:
      - $ref: '#/components/parameters/RequestIdHeader'
    get:
      tags: [web]
      operationId: webPage
      summary: The web page
      description: |
        One self-contained HTML page (styles and script inline, nothing fetched from elsewhere)
        that lists the libraries, draws a gridworld with every state's chosen policy and
        action under a discount spec set with its controls, plots the policies' timelines at a
        clicked state, and draws a rollout. It uses only the operations of this document. Its
        query string sets the controls' first values: `library`, `state`, `kind`
        (`horizon`, `hyperbolic`, `exponential`, `window`), `steps`, `rate`, `gamma`, `from`,
        `to`, `k` (an integer or `exact`).
      responses:
        '200':
          description: The page.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            text/html:
              schema:
                type: string
                minLength: 1
        '405':
          $ref: '#/components/responses/MethodNotAllowed'

  /healthz:
    parameters:
      - $ref: '#/components/parameters/RequestIdHeader'
    get:
      tags: [health]
      operationId: healthz
      summary: Liveness
      description: 200 while the process runs.
      responses:
        '200':
          description: The process is running.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
              example: {status: ok}
        '405':
          $ref: '#/components/responses/MethodNotAllowed'

  /readyz:
    parameters:
      - $ref: '#/components/parameters/RequestIdHeader'
    get:
      tags: [health]
      operationId: readyz
      summary: Readiness
      description: 200 once the libraries are loaded, 503 before.
      responses:
        '200':
          description: The libraries are loaded.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Readiness'
              example: {status: ready, libraries: 1}
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '503':
          $ref: '#/components/responses/Unavailable'

  /metrics:
    parameters:
      - $ref: '#/components/parameters/RequestIdHeader'
    get:
      tags: [health]
      operationId: metrics
      summary: Prometheus metrics
      description: |
        The Prometheus text exposition format: requests, latencies, decisions by library,
        errors by kind.
      responses:
        '200':
          description: Metrics in the Prometheus text format (version 0.0.4).
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            text/plain:
              schema:
                type: string
        '405':
          $ref: '#/components/responses/MethodNotAllowed'

  /openapi.json:
    parameters:
      - $ref: '#/components/parameters/RequestIdHeader'
    get:
      tags: [health]
      operationId: openapi
      summary: This document
      description: This document as JSON (the same as `api/openapi.yaml`).
      responses:
        '200':
          description: The OpenAPI document.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                type: object
                required: [openapi, info, paths]
        '405':
          $ref: '#/components/responses/MethodNotAllowed'

  /v1/libraries:
    parameters:
      - $ref: '#/components/parameters/RequestIdHeader'
    get:
      tags: [libraries]
      operationId: listLibraries
      summary: The libraries being served
      responses:
        '200':
          description: One summary per library, ordered by id.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/LibraryList'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/libraries/{id}:
    parameters:
      - $ref: '#/components/parameters/LibraryId'
      - $ref: '#/components/parameters/RequestIdHeader'
    get:
      tags: [libraries]
      operationId: getLibrary
      summary: One library's summary
      responses:
        '200':
          description: The summary.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AnyLibrarySummary'
              example:
                id: fig5
                name: fig5
                states: 25
                policies: [A, B, C, D, E]
                actions: [up, down, left, right]
                gammas: 64
                horizon: 256
                timeline_source: exact
                has_model: true
                default_k: 30
                max_k: 1000
                version: 0
                learning: null
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/libraries/{id}/model:
    parameters:
      - $ref: '#/components/parameters/LibraryId'
      - $ref: '#/components/parameters/RequestIdHeader'
    get:
      tags: [libraries]
      operationId: getLibraryModel
      summary: The MDP a library was built from
      description: |
        The library's model document as stored in its file: a gridworld
        (`{"gridworld": {"map", "rewards", "slip", "step_reward"}, …}`) or a general MDP
        (`{"actions", "start", "transitions", …}`). 404 when the library has none
        (`has_model: false` in its summary).
      responses:
        '200':
          description: The model document.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Model'
              example:
                name: demo
                gridworld:
                  map: ['S....', '.#..A', '....B']
                  rewards: {A: 1.0, B: 2.0}
                  slip: 0.0
                  step_reward: 0.0
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/libraries/{id}/decide:
    parameters:
      - $ref: '#/components/parameters/LibraryId'
      - $ref: '#/components/parameters/RequestIdHeader'
    post:
      tags: [decisions]
      operationId: decide
      summary: One decision
      description: |
        The values of the library's policies (or of the subset given) at `state` under
        `discount` with order `k`, and the policy of largest value among those that act
        there, with its action. Ties: values within 1e-9·(1 + |largest|) of the largest are
        tied and the policy listed first wins.
      requestBody:
        required: true
        description: At most 1 MiB.
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/AnyDecideRequest'
            examples:
              horizon:
                summary: Rewards within 20 steps, the library's default k
                value:
                  state: '0,0'
                  discount: {kind: horizon, steps: 20}
              hyperbolic:
                summary: Hyperbolic discounting, nothing after step 30, k = 50, two policies
                value:
                  state: 0
                  discount: {kind: hyperbolic, rate: 0.2, power: 1.0, deadline: 30}
                  k: 50
                  policies: [A, C]
                  id: req-17
              exact:
                summary: A mixture on the undistorted timeline
                value:
                  state: '0,0'
                  k: exact
                  discount:
                    kind: mixture
                    terms:
                      - {weight: 0.7, discount: {kind: exponential, gamma: 0.95}}
                      - {weight: 0.3, discount: {kind: window, from: 10, to: 50}}
      responses:
        '200':
          description: The decision.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AnyDecision'
              example:
                state: '0,0'
                policy: B
                action: right
                value: 1.93
                k: 30
                values:
                  - {policy: A, value: 0.99, action: up}
                  - {policy: B, value: 1.93, action: right}
                version: 0
        '400':
          $ref: '#/components/responses/BadRequest'
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/libraries/{id}/decide/batch:
    parameters:
      - $ref: '#/components/parameters/LibraryId'
      - $ref: '#/components/parameters/RequestIdHeader'
    post:
      tags: [decisions]
      operationId: decideBatch
      summary: Many decisions
      description: |
        One result per request, in request order: a decision, or `{"error": problem}` for a
        request that fails (with its `id`, if it had one). A failing item does not fail the
        batch.
      requestBody:
        required: true
        description: At most 16 MiB and 10 000 requests.
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/BatchRequest'
            example:
              requests:
                - {id: 1, state: '0,0', discount: {kind: horizon, steps: 20}}
                - {id: 2, state: '0,0', discount: {kind: horizon, steps: 5}}
                - {id: 3, state: no-such-state, discount: {kind: horizon, steps: 20}}
      responses:
        '200':
          description: The results, in request order.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/BatchResponse'
        '400':
          $ref: '#/components/responses/BadRequest'
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/libraries/{id}/timeline:
    parameters:
      - $ref: '#/components/parameters/LibraryId'
      - $ref: '#/components/parameters/RequestIdHeader'
    get:
      tags: [libraries]
      operationId: timeline
      summary: A policy's timeline at a state
      description: |
        The Post-k timeline g̃_k(τ*) at τ*_i = H^(i/(N−1)), i = 0..N−1 (H the library's
        horizon, N = `points`); with `k=exact`, the exact timeline g(τ) at τ = 1..H
        (`points` is then ignored; 422 on a Laplace-only library).
      parameters:
        - name: state
          in: query
          required: true
          description: A state label, or else a state index.
          schema:
            type: string
            minLength: 1
          example: '0,0'
        - name: policy
          in: query
          required: true
          description: A policy name.
          schema:
            type: string
            minLength: 1
          example: A
        - name: k
          in: query
          required: false
          description: An integer from 1 to `max_k`, or `exact`. Default the library's `default_k`.
          schema:
            $ref: '#/components/schemas/K'
        - name: points
          in: query
          required: false
          description: Number of τ* points N.
          schema:
            type: integer
            minimum: 2
            maximum: 4096
            default: 64
      responses:
        '200':
          description: The timeline.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Timeline'
        '400':
          $ref: '#/components/responses/BadRequest'
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

    post:
      tags: [libraries]
      operationId: timelineAtObservation
      summary: A row's timeline at an observation (model libraries)
      description: |
        On a model library: the Post-k timeline g̃_k(τ*) of one row (`policy`, a policy or, for
        Q-heads, an action) at τ*_i = H^(i/(N−1)), i = 0..N−1, from the network's heads at
        `observation` (reference §2.8's fit of Φ_k). A tabular library refuses it (422): its
        timelines are read at a state, with `GET`.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/ObservationTimelineRequest'
            example:
              observation: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
              policy: p0
              k: 3
              points: 16
      responses:
        '200':
          description: The timeline.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ObservationTimeline'
        '400':
          $ref: '#/components/responses/BadRequest'
        '404':
          $ref: '#/components/responses/NotFound'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/libraries/{id}/episodes:
    parameters:
      - $ref: '#/components/parameters/LibraryId'
      - $ref: '#/components/parameters/RequestIdHeader'
    post:
      tags: [episodes]
      operationId: createEpisode
      summary: Start an episode
      description: |
        Starts an episode at step t = 0 with this spec and returns the first decision. The
        episode keeps the library it started on, across reloads, until it is deleted or
        has been idle for the configured timeout (see README).
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/AnyEpisodeCreateRequest'
            example:
              state: '0,0'
              discount: {kind: horizon, steps: 20}
      responses:
        '201':
          description: The episode and its decision at t = 0.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/EpisodeCreateResponse'
        '400':
          $ref: '#/components/responses/BadRequest'
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          description: |
            The maximum number of open episodes is reached (configurable, see README), or
            the service is not ready.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'

  /v1/episodes/{id}/step:
    parameters:
      - $ref: '#/components/parameters/EpisodeId'
      - $ref: '#/components/parameters/RequestIdHeader'
    post:
      tags: [episodes]
      operationId: stepEpisode
      summary: Advance an episode one step
      description: |
        Advances the episode to step t + 1 and decides at the given state under the spec
        shifted to that step: a horizon's steps become max(T − t, 0), a window's bounds
        max(a − t, 0) and b − t, piecewise points move left by t, a deadline becomes
        max(D − t, 0); exponential and hyperbolic shapes stay. Shifted specs are never
        rejected.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/AnyEpisodeStepRequest'
            example: {state: '0,1'}
      responses:
        '200':
          description: The episode's new step and its decision.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/EpisodeStepResponse'
        '400':
          $ref: '#/components/responses/BadRequest'
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/episodes/{id}:
    parameters:
      - $ref: '#/components/parameters/EpisodeId'
      - $ref: '#/components/parameters/RequestIdHeader'
    delete:
      tags: [episodes]
      operationId: deleteEpisode
      summary: End an episode
      responses:
        '204':
          description: The episode is ended and forgotten.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/libraries/{id}/rollout:
    parameters:
      - $ref: '#/components/parameters/LibraryId'
      - $ref: '#/components/parameters/RequestIdHeader'
    post:
      tags: [rollouts]
      operationId: rollout
      summary: Run an episode on the library's model
      description: |
        Algorithm 1 run inside the server on the library's model: at every step the spec is
        shifted and the policy re-selected. The run stops at a terminal state or where no
        policy acts (`terminated: false`), or after `max_steps`. 422 for a library without a
        model.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/RolloutRequest'
            example:
              state: '0,0'
              discount: {kind: horizon, steps: 20}
              k: exact
              seed: 7
      responses:
        '200':
          description: The steps taken.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Rollout'
              example:
                steps:
                  - {t: 0, state: '0,0', policy: B, action: right, reward: 0.0}
                  - {t: 1, state: '0,1', policy: B, action: right, reward: 2.0}
                total_reward: 2.0
                terminated: true
                final_state: '0,2'
        '400':
          $ref: '#/components/responses/BadRequest'
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/libraries/{id}/transitions:
    parameters:
      - $ref: '#/components/parameters/LibraryId'
      - $ref: '#/components/parameters/RequestIdHeader'
    post:
      tags: [learning]
      operationId: postTransitions
      summary: Teach a library (learning while serving)
      description: |
        Logged transitions `(s, a, r, s2, done, prob?)` for a library that learns while
        serving (reference §7.10). Only on a server started with `--learn`; without it the
        route answers 404 with a detail that says how to enable it. Needs
        `Authorization: Bearer $FECHNER_LEARN_TOKEN` (checked before the body is read).
        Every item is checked first, and a batch with one bad item is refused whole (422
        naming the item and the field, e.g. `transitions[3].a`); the answer comes only once
        the batch is durable in the log. A batch sent again with the same `Idempotency-Key`
        is answered with its first sequence numbers and not stored twice. 503 when the log
        cannot store it (an unwritable or full data directory, a NATS broker that does not
        acknowledge): nothing of that batch was acknowledged.
      security:
        - learnToken: []
      parameters:
        - name: Idempotency-Key
          in: header
          required: false
          description: 1 to 128 visible ASCII characters naming this batch.
          schema:
            type: string
            minLength: 1
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/TransitionsRequest'
            example:
              transitions:
                - {s: '0,0', a: right, r: 0.0, s2: '0,1', done: false}
                - {s: '0,1', a: right, r: 0.0, s2: '0,2', done: false, prob: 0.25}
      responses:
        '200':
          description: The batch is in the log.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TransitionsAccepted'
              example: {accepted: 2, sequence: 2}
        '400':
          $ref: '#/components/responses/BadRequest'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/weights:
    parameters:
      - $ref: '#/components/parameters/RequestIdHeader'
    post:
      tags: [heads]
      operationId: weights
      summary: Coefficients for value heads on a γ grid
      description: |
        Coefficients `c` (one per discount factor of `gammas`) such that, for any timeline g
        over τ = 1..H and value heads `V_j = Σ_t γ_j^t r_t` (the ordinary convention) known to
        a relative precision ε (`|V̂_j − V_j| ≤ ε·Σ_τ |g(τ)|`), `Σ_j c_j V̂_j` is the Post-k
        value of the spec, `Σ_τ F_k(τ) g(τ)`, to within `error_bound · Σ_τ |g(τ)|`. An agent
        applies `c` to its own heads, batched, on its own device. `k` defaults to the largest
        order the grid and precision support (`max_k`), up to 10; `horizon` H to 1024 (the
        Laplace-only library default). The grid's factorisation is computed once per
        (grid, precision, H) and kept in a bounded cache; the coefficients once per spec and k.
      requestBody:
        required: true
        description: At most 1 MiB.
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/WeightsRequest'
            example:
              gammas: [0.5, 0.7, 0.8, 0.9, 0.95, 0.97, 0.98, 0.99, 0.995, 0.999]
              discount: {kind: horizon, steps: 20}
              precision: 0.001
      responses:
        '200':
          description: The coefficients.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Weights'
        '400':
          $ref: '#/components/responses/BadRequest'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/decide:
    parameters:
      - $ref: '#/components/parameters/RequestIdHeader'
    post:
      tags: [heads]
      operationId: decideHeads
      summary: One decision among rows of value heads sent inline
      description: |
        `values` holds one row of heads per policy or per action (Q-heads), in the `V_γ`
        convention on `gammas`; the answer is the row of largest value under the spec (the
        coefficients of `POST /v1/weights` applied to each row), its name, every row's value,
        k and the `error_bound` of each value (as for `POST /v1/weights`). Rows are named by
        `names`, else `"0"`, `"1"`, …. Ties as for libraries.
      requestBody:
        required: true
        description: At most 1 MiB.
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/HeadsDecideRequest'
            example:
              gammas: [0.5, 0.7, 0.8, 0.9, 0.95, 0.97, 0.98, 0.99, 0.995, 0.999]
              discount: {kind: horizon, steps: 20}
              precision: 0.001
              values:
                - [0.25, 0.49, 0.64, 0.81, 0.9025, 0.9409, 0.9604, 0.9801, 0.990025, 0.998001]
                - [0.0, 0.0, 0.004, 0.1, 0.3, 0.43, 0.5, 0.62, 0.69, 0.76]
              names: [near, far]
      responses:
        '200':
          description: The decision.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/HeadsDecision'
        '400':
          $ref: '#/components/responses/BadRequest'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

  /v1/decide/batch:
    parameters:
      - $ref: '#/components/parameters/RequestIdHeader'
    post:
      tags: [heads]
      operationId: decideHeadsBatch
      summary: Many decisions on one grid and spec
      description: |
        One grid and spec, many value matrices (an agent acting in many environments at
        once): one result per matrix of `values`, in order, a decision as `POST /v1/decide`
        gives for it or `{"error": problem}` for a matrix that fails (a row of the wrong
        length, a number that is not finite, as many `names` as rows but not here). The batch
        as a whole fails (422) for a bad grid, spec, k or precision, or more than 10 000
        matrices.
      requestBody:
        required: true
        description: At most 16 MiB and 10 000 matrices.
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/HeadsBatchRequest'
      responses:
        '200':
          description: The results, in the order of `values`.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/HeadsBatchResponse'
        '400':
          $ref: '#/components/responses/BadRequest'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

  /admin/reload:
    parameters:
      - $ref: '#/components/parameters/RequestIdHeader'
    post:
      tags: [admin]
      operationId: reload
      summary: Re-read the libraries
      description: |
        Re-reads the policies directory (SIGHUP does the same). Needs
        `Authorization: Bearer $FECHNER_ADMIN_TOKEN`; when that variable is unset the route
        is disabled and answers 404 (kind `admin-disabled`, whose detail says to set
        `FECHNER_ADMIN_TOKEN` or `--admin-token`). Open episodes keep the library they started
        on. A directory that fails to load leaves the libraries being served as they were
        (422). A reload whose request times out or goes away stops between files and installs
        nothing.
      security:
        - bearerAuth: []
      responses:
        '200':
          description: The ids of the libraries now served.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ReloadResult'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '404':
          $ref: '#/components/responses/NotFound'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '422':
          $ref: '#/components/responses/Unprocessable'
        '503':
          $ref: '#/components/responses/Unavailable'

components:
  securitySchemes:
    bearerAuth:
      type: http
      scheme: bearer
      description: The value of `FECHNER_ADMIN_TOKEN` in the server's environment.
    learnToken:
      type: http
      scheme: bearer
      description: The value of `--learn-token` (`FECHNER_LEARN_TOKEN`).

  headers:
    RequestId:
      description: "The request's id (the client's `x-request-id`, if it sent one, else a new one)."
      required: true
      schema:
        type: string
        minLength: 1

  parameters:
    RequestIdHeader:
      name: x-request-id
      in: header
      required: false
      description: An id for this request, echoed in the response's `x-request-id` and logs.
      schema:
        type: string
        minLength: 1
    LibraryId:
      name: id
      in: path
      required: true
      description: A library id (the stem of its file; `fig5` for the built-in library).
      schema:
        type: string
        minLength: 1
      example: fig5
    EpisodeId:
      name: id
      in: path
      required: true
      description: An episode id, as returned by `POST /v1/libraries/{id}/episodes`.
      schema:
        $ref: '#/components/schemas/EpisodeId'

  responses:
    BadRequest:
      description: Malformed JSON or an unparseable query string.
      headers:
        x-request-id:
          $ref: '#/components/headers/RequestId'
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
    Unauthorized:
      description: A missing or wrong admin token (or learn token, for transitions).
      headers:
        x-request-id:
          $ref: '#/components/headers/RequestId'
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
    NotFound:
      description: |
        An unknown library, episode or path, a library's model when it has none (and the
        admin routes when no admin token is configured).
      headers:
        x-request-id:
          $ref: '#/components/headers/RequestId'
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
    MethodNotAllowed:
      description: The path exists but does not take this method.
      headers:
        x-request-id:
          $ref: '#/components/headers/RequestId'
        Allow:
          description: The methods the path takes (`GET, HEAD`, `POST`, `GET, HEAD, POST`, `DELETE`).
          schema:
            type: string
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
    PayloadTooLarge:
      description: The body is larger than 1 MiB (16 MiB for a batch).
      headers:
        x-request-id:
          $ref: '#/components/headers/RequestId'
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
    UnsupportedMediaType:
      description: |
        The body is not `application/json`; the detail says how to send it
        (`curl --json` or `-H 'content-type: application/json'`).
      headers:
        x-request-id:
          $ref: '#/components/headers/RequestId'
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
    Unprocessable:
      description: |
        Well-formed but invalid: an unknown state or policy, a spec out of range, a k out of
        range, more than 10 000 batch items, a rollout on a library without a model.
      headers:
        x-request-id:
          $ref: '#/components/headers/RequestId'
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
    Unavailable:
      description: |
        The libraries are not loaded yet, the transition log cannot store a batch, the
        request timed out, the episode table is full, or
        more requests are in flight than the service is configured for
        (`--max-concurrent-requests`, default 1024; such a request is refused at once, not
        queued); retry after `Retry-After` seconds. A timeout carries no `Retry-After`: the
        same request would time out again (its detail says to split the batch or raise the
        limit), and its work was stopped.
      headers:
        x-request-id:
          $ref: '#/components/headers/RequestId'
        Retry-After:
          description: Seconds to wait before retrying.
          required: false
          schema:
            type: integer
            minimum: 0
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'

  schemas:
    Problem:
      description: |
        RFC 9457 problem details. `detail` says what to fix, naming the offending field as
        a JSON path where there is one (e.g. `discount.terms[1].discount.rate`). Other
        members may be added as RFC 9457 allows.
      type: object
      required: [type, title, status, detail]
      properties:
        type:
          type: string
          minLength: 1
          description: A URI reference identifying the kind of problem (`about:blank` allowed).
        title:
          type: string
          minLength: 1
          description: A short summary of the kind of problem.
        status:
          type: integer
          minimum: 400
          maximum: 599
          description: The HTTP status code.
        detail:
          type: string
          minLength: 1
          description: What is wrong with this request and how to fix it.
      examples:
        - type: about:blank
          title: Unprocessable Content
          status: 422
          detail: 'discount.gamma: must be in (0, 1), got 1.5'

    Health:
      type: object
      required: [status]
      additionalProperties: false
      properties:
        status:
          const: ok

    ReloadResult:
      type: object
      required: [libraries]
      additionalProperties: false
      properties:
        libraries:
          description: The ids of the libraries now served, sorted.
          type: array
          items:
            type: string

    Readiness:
      type: object
      required: [status, libraries]
      additionalProperties: false
      properties:
        status:
          const: ready
        libraries:
          description: How many libraries are being served.
          type: integer
          minimum: 1

    K:
      description: |
        The Post order of the inversion: an integer from 1 to 1000 (a library answers up to
        its `max_k`), or `"exact"` for values on the undistorted timeline (libraries with
        exact timelines only).
      oneOf:
        - type: integer
          minimum: 1
          maximum: 1000
        - const: exact

    State:
      description: A state label (a string), or a state index (an integer).
      oneOf:
        - type: string
          minLength: 1
        - type: integer
          minimum: 0

    EpisodeId:
      description: An opaque episode id; pass it back unchanged.
      type: string
      minLength: 1

    Deadline:
      description: |
        Optional deadline D: the discount function is multiplied by 1 on [0, D] and 0 after
        (Algorithm 1's separate horizon).
      type: number
      minimum: 0

    Discount:
      description: |
        A discount function f(τ*) ≥ 0. Unknown kinds or fields, NaN and out-of-range numbers
        are refused with 422.
      oneOf:
        - $ref: '#/components/schemas/ExponentialDiscount'
        - $ref: '#/components/schemas/HyperbolicDiscount'
        - $ref: '#/components/schemas/HorizonDiscount'
        - $ref: '#/components/schemas/WindowDiscount'
        - $ref: '#/components/schemas/PiecewiseDiscount'
        - $ref: '#/components/schemas/MixtureDiscount'

    ExponentialDiscount:
      description: f = γ^τ*.
      type: object
      required: [kind, gamma]
      additionalProperties: false
      properties:
        kind:
          const: exponential
        gamma:
          type: number
          exclusiveMinimum: 0
          exclusiveMaximum: 1
        deadline:
          $ref: '#/components/schemas/Deadline'
      examples:
        - {kind: exponential, gamma: 0.95}

    HyperbolicDiscount:
      description: f = (1 + rate·τ*)^(−power).
      type: object
      required: [kind, rate]
      additionalProperties: false
      properties:
        kind:
          const: hyperbolic
        rate:
          type: number
          exclusiveMinimum: 0
        power:
          type: number
          exclusiveMinimum: 0
          default: 1
        deadline:
          $ref: '#/components/schemas/Deadline'
      examples:
        - {kind: hyperbolic, rate: 0.2, power: 1.0}

    HorizonDiscount:
      description: f = 1 on [0, steps] and 0 after (steps = 0 makes every value 0).
      type: object
      required: [kind, steps]
      additionalProperties: false
      properties:
        kind:
          const: horizon
        steps:
          type: integer
          minimum: 0
        deadline:
          $ref: '#/components/schemas/Deadline'
      examples:
        - {kind: horizon, steps: 40}

    WindowDiscount:
      description: f = 1 on (from, to] and 0 elsewhere; `to` omitted or null is ∞. `from` < `to`.
      type: object
      required: [kind, from]
      additionalProperties: false
      properties:
        kind:
          const: window
        from:
          type: number
          minimum: 0
        to:
          type: [number, 'null']
          exclusiveMinimum: 0
        deadline:
          $ref: '#/components/schemas/Deadline'
      examples:
        - {kind: window, from: 10, to: 50}

    PiecewiseDiscount:
      description: |
        Linear between points [τ*, f], τ* strictly increasing, 0 ≤ f ≤ 1e300; the first value is held
        before the first point and the last after the last.
      type: object
      required: [kind, points]
      additionalProperties: false
      properties:
        kind:
          const: piecewise
        points:
          type: array
          minItems: 1
          maxItems: 256
          items:
            type: array
            minItems: 2
            maxItems: 2
            prefixItems:
              - type: number
                description: τ*
              - type: number
                minimum: 0
                maximum: 1.0e+300
                description: f(τ*), at most 1e300
        deadline:
          $ref: '#/components/schemas/Deadline'
      examples:
        - {kind: piecewise, points: [[0, 1], [10, 1], [20, 0]]}

    MixtureDiscount:
      description: |
        Σ weight·f over 1 to 16 terms; mixtures nest at most 4 deep; Σ weight × (the term's
        largest value) is at most 1e300.
      type: object
      required: [kind, terms]
      additionalProperties: false
      properties:
        kind:
          const: mixture
        terms:
          type: array
          minItems: 1
          maxItems: 16
          items:
            $ref: '#/components/schemas/MixtureTerm'
      examples:
        - kind: mixture
          terms:
            - {weight: 0.7, discount: {kind: exponential, gamma: 0.95}}
            - {weight: 0.3, discount: {kind: horizon, steps: 10}}

    MixtureTerm:
      type: object
      required: [weight, discount]
      additionalProperties: false
      properties:
        weight:
          type: number
          minimum: 0
        discount:
          $ref: '#/components/schemas/Discount'

    DecideRequest:
      type: object
      required: [state, discount]
      properties:
        state:
          $ref: '#/components/schemas/State'
        discount:
          $ref: '#/components/schemas/Discount'
        k:
          $ref: '#/components/schemas/K'
        policies:
          description: Decide among these policies only (by name); `values` then lists them in library order.
          type: array
          minItems: 1
          items:
            type: string
            minLength: 1
        id:
          description: Any JSON value, echoed in the decision (useful in batches) as the client wrote it, less the whitespace between its tokens (numbers and escapes are kept as sent). An id whose escapes do not decode (a lone surrogate such as "\ud800") is refused with 422.

    PolicyValue:
      type: object
      required: [policy, value, action]
      additionalProperties: false
      properties:
        policy:
          type: string
        value:
          type: number
          description: The policy's value at the state under the spec.
        action:
          type: [string, 'null']
          description: |
            The policy's action at the state (its most probable one for a stochastic policy,
            the first on a tie); null where it takes none.
        action_probs:
          description: A stochastic policy's action distribution at the state.
          type: object
          additionalProperties:
            type: number
            minimum: 0
            maximum: 1

    Decision:
      type: object
      required: [state, policy, action, value, k, values, version]
      additionalProperties: false
      properties:
        state:
          type: string
          description: The state's label.
        policy:
          type: [string, 'null']
          description: The chosen policy; null in a terminal state or where no policy acts.
        action:
          type: [string, 'null']
          description: The chosen policy's action; null when `policy` is.
        value:
          type: [number, 'null']
          description: The chosen policy's value; null when `policy` is.
        k:
          $ref: '#/components/schemas/K'
        values:
          type: array
          description: Every policy's value, in library order (only the subset, if one was given).
          items:
            $ref: '#/components/schemas/PolicyValue'
        error_bound:
          description: |
            Laplace-only libraries only: their values come from samples alone, and this is
            how far each may be off (the ErrorBound schema); a library with exact timelines
            carries none.
          type: number
          minimum: 0
        version:
          type: integer
          minimum: 0
          description: The version of the library the decision was made on (reference §7.10); 0 for a library as loaded from its file, which is every library that does not learn.
        id:
          description: The request's `id`, when it had one.

    BatchRequest:
      type: object
      required: [requests]
      properties:
        requests:
          type: array
          maxItems: 10000
          items:
            $ref: '#/components/schemas/AnyDecideRequest'

    BatchError:
      type: object
      required: [error]
      additionalProperties: false
      properties:
        error:
          $ref: '#/components/schemas/Problem'
        id:
          description: The request's `id`, when it had one.

    BatchResponse:
      type: object
      required: [results]
      additionalProperties: false
      properties:
        results:
          type: array
          maxItems: 10000
          items:
            oneOf:
              - $ref: '#/components/schemas/Decision'
              - $ref: '#/components/schemas/HeadsDecision'
              - $ref: '#/components/schemas/BatchError'

    Gammas:
      description: A γ grid, 8 to 512 factors strictly increasing in (0, 1) (any spacing).
      type: array
      minItems: 8
      maxItems: 512
      items:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1

    Precision:
      description: |
        The relative precision ε of the heads: `|V̂_j − V_j| ≤ ε·Σ_τ |g(τ)|`. Required: the
        error bound, the regularization of the fit and `max_k` depend on it, and heads
        estimated by a network are nowhere near exact (1e-3 is typical), so no default could
        be right.
      type: number
      exclusiveMinimum: 0
      exclusiveMaximum: 1

    HeadsK:
      description: |
        The Post order: an integer from 1 to the grid's `max_k`; default the largest order the
        grid and precision support, up to 10: `min(max_k, 10)`. `"exact"` is refused (heads
        are Laplace samples).
      type: integer
      minimum: 1
      maximum: 1000

    InlineHorizon:
      description: H, the timeline range the fit covers (τ = 1..H); default 1024, the Laplace-only library default.
      type: integer
      minimum: 1
      maximum: 65536
      default: 1024

    ErrorBound:
      description: |
        b ≥ 0: for any timeline g over τ = 1..H and samples good to the stated precision ε
        (`|V̂_j − V_j| ≤ ε·Σ_τ |g(τ)|`), `|Σ_j c_j V̂_j − Σ_τ F_k(τ) g(τ)| ≤ b · Σ_τ |g(τ)|`.
        It is `max_{τ=1..H} |Σ_j c_j γ_j^(τ−1) − F_k(τ)| + ε·Σ_j |c_j|` (reference §2.8):
        the fit's residual at every τ plus the noise gain. Every answer from samples alone
        (heads inline, a Laplace-only library, a model library) carries it; answers from
        exact timelines carry none.
      type: number
      minimum: 0

    WeightsRequest:
      type: object
      required: [gammas, discount, precision]
      properties:
        gammas:
          $ref: '#/components/schemas/Gammas'
        discount:
          $ref: '#/components/schemas/Discount'
        precision:
          $ref: '#/components/schemas/Precision'
        k:
          $ref: '#/components/schemas/HeadsK'
        horizon:
          $ref: '#/components/schemas/InlineHorizon'

    Weights:
      type: object
      required: [coefficients, k, max_k, error_bound]
      additionalProperties: false
      properties:
        coefficients:
          description: '`c`, one per factor of `gammas`, in grid order: a value is `Σ_j c_j V_j`.'
          type: array
          minItems: 8
          maxItems: 512
          items:
            type: number
        k:
          type: integer
          minimum: 1
          maximum: 1000
          description: The order used.
        max_k:
          type: integer
          minimum: 1
          maximum: 1000
          description: |
            The largest k the grid answers at this precision: the error bound stays below
            5e-3 for every horizon spec T = 1, 1.25, 1.25², … ≤ H (as a Laplace-only library's
            `max_k`); at least 1.
        error_bound:
          $ref: '#/components/schemas/ErrorBound'

    ValueRow:
      description: One row of heads, V_γj for every factor of `gammas`, in the ordinary convention V_γ = Σ_t γ^t r_t.
      type: array
      minItems: 8
      maxItems: 512
      items:
        type: number

    ValueMatrix:
      description: One row of heads per policy or action.
      type: array
      minItems: 1
      items:
        $ref: '#/components/schemas/ValueRow'

    HeadsDecideRequest:
      type: object
      required: [gammas, discount, precision, values]
      properties:
        gammas:
          $ref: '#/components/schemas/Gammas'
        discount:
          $ref: '#/components/schemas/Discount'
        precision:
          $ref: '#/components/schemas/Precision'
        k:
          $ref: '#/components/schemas/HeadsK'
        horizon:
          $ref: '#/components/schemas/InlineHorizon'
        values:
          $ref: '#/components/schemas/ValueMatrix'
        names:
          description: One name per row (default `"0"`, `"1"`, …).
          type: array
          minItems: 1
          items:
            type: string
        id:
          description: Any JSON value, echoed in the decision (as for a library's decide).

    HeadsBatchRequest:
      type: object
      required: [gammas, discount, precision, values]
      properties:
        gammas:
          $ref: '#/components/schemas/Gammas'
        discount:
          $ref: '#/components/schemas/Discount'
        precision:
          $ref: '#/components/schemas/Precision'
        k:
          $ref: '#/components/schemas/HeadsK'
        horizon:
          $ref: '#/components/schemas/InlineHorizon'
        values:
          description: The value matrices, one per decision.
          type: array
          maxItems: 10000
          items:
            $ref: '#/components/schemas/ValueMatrix'
        names:
          description: One name per row, for every matrix (default `"0"`, `"1"`, …).
          type: array
          minItems: 1
          items:
            type: string

    HeadsDecision:
      description: |
        A decision among rows of heads that are not read at a state: heads sent inline, or a
        model library's network output for an observation. As a library's decision, with the
        chosen row's `index` in place of `state`, and the `error_bound` of every value.
      type: object
      required: [index, policy, action, value, k, values, error_bound]
      additionalProperties: false
      properties:
        index:
          type: [integer, 'null']
          minimum: 0
          description: The chosen row (its position in `values`); null where no row acts.
        policy:
          type: [string, 'null']
          description: |
            The chosen row's name: a `names` entry (inline), a policy (a model library with
            `heads: policies`) or an action (`heads: actions`, Q-heads).
        action:
          type: [string, 'null']
          description: |
            The chosen row's action: for Q-heads the row's own action, for policy heads the
            network's `actions` output where it has one; null where none is known (heads sent
            inline).
        value:
          type: [number, 'null']
          description: The chosen row's value.
        k:
          $ref: '#/components/schemas/K'
        values:
          type: array
          description: Every row's value, in row order (only the subset, if one was given).
          items:
            $ref: '#/components/schemas/PolicyValue'
        error_bound:
          $ref: '#/components/schemas/ErrorBound'
        version:
          type: integer
          minimum: 0
          description: |
            A model library's decisions only: the version of the library, always 0 (a model
            library is its network as loaded; nothing learns it while it serves). Heads sent
            inline belong to no library and carry none.
        id:
          description: The request's `id`, when it had one.

    HeadsBatchResponse:
      type: object
      required: [results]
      additionalProperties: false
      properties:
        results:
          type: array
          maxItems: 10000
          items:
            oneOf:
              - $ref: '#/components/schemas/HeadsDecision'
              - $ref: '#/components/schemas/BatchError'

    Observation:
      description: |
        An observation of a model library: `observation_size` finite numbers, each within the
        range of f32 (the network's input type). The wrong length, a number that is not finite
        (`1e999`) or beyond f32, or anything that is not a number is a 422 naming the index.
      type: array
      minItems: 1
      items:
        type: number

    ObservationDecideRequest:
      description: A decide request on a model library (`observation` in place of `state`).
      type: object
      required: [observation, discount]
      properties:
        observation:
          $ref: '#/components/schemas/Observation'
        discount:
          $ref: '#/components/schemas/Discount'
        k:
          $ref: '#/components/schemas/HeadsK'
        policies:
          description: Decide among these rows only (policies, or actions for Q-heads).
          type: array
          minItems: 1
          items:
            type: string
            minLength: 1
        id:
          description: Any JSON value, echoed in the decision.

    AnyDecideRequest:
      description: |
        `state` for a tabular library, `observation` for a model library; each refuses the
        other with a 422 that says which it takes.
      oneOf:
        - $ref: '#/components/schemas/DecideRequest'
        - $ref: '#/components/schemas/ObservationDecideRequest'

    AnyDecision:
      description: A tabular library's decision (at a state), or a model library's (at an observation).
      oneOf:
        - $ref: '#/components/schemas/Decision'
        - $ref: '#/components/schemas/HeadsDecision'

    ObservationEpisodeCreateRequest:
      type: object
      required: [observation, discount]
      properties:
        observation:
          $ref: '#/components/schemas/Observation'
        discount:
          $ref: '#/components/schemas/Discount'
        k:
          $ref: '#/components/schemas/HeadsK'

    AnyEpisodeCreateRequest:
      oneOf:
        - $ref: '#/components/schemas/EpisodeCreateRequest'
        - $ref: '#/components/schemas/ObservationEpisodeCreateRequest'

    ObservationEpisodeStepRequest:
      type: object
      required: [observation]
      properties:
        observation:
          $ref: '#/components/schemas/Observation'

    AnyEpisodeStepRequest:
      description: The new state (tabular library) or observation (model library).
      oneOf:
        - $ref: '#/components/schemas/EpisodeStepRequest'
        - $ref: '#/components/schemas/ObservationEpisodeStepRequest'

    ObservationTimelineRequest:
      type: object
      required: [observation, policy]
      properties:
        observation:
          $ref: '#/components/schemas/Observation'
        policy:
          type: string
          minLength: 1
          description: A row's name (a policy; an action for Q-heads).
        k:
          $ref: '#/components/schemas/HeadsK'
        points:
          type: integer
          minimum: 2
          maximum: 4096
          default: 64

    ObservationTimeline:
      type: object
      required: [policy, k, tau, g, error_bound]
      additionalProperties: false
      properties:
        policy:
          type: string
        k:
          $ref: '#/components/schemas/K'
        tau:
          type: array
          minItems: 2
          items:
            type: number
            exclusiveMinimum: 0
          description: τ*, increasing from 1 to H.
        g:
          type: array
          minItems: 2
          items:
            type: number
          description: The Post-k timeline at each `tau`.
        error_bound:
          $ref: '#/components/schemas/ErrorBound'

    ModelLibrarySummary:
      type: object
      required: [id, name, observation_size, heads, policies, actions, gammas, horizon, precision, timeline_source, has_model, default_k, max_k]
      additionalProperties: false
      properties:
        id:
          type: string
          minLength: 1
          description: The library's id (its manifest's file stem).
        name:
          type: string
        observation_size:
          type: integer
          minimum: 1
          description: d, the length of an observation.
        heads:
          enum: [policies, actions]
          description: '`policies`: one row of heads per policy; `actions`: one row per action (Q-heads).'
        policies:
          type: array
          minItems: 1
          items:
            type: string
          description: The rows' names, in row order (policies, or actions for Q-heads).
        actions:
          type: array
          items:
            type: string
          description: Action names (those of the network's actions output, or the rows for Q-heads).
        gammas:
          type: integer
          minimum: 8
          maximum: 512
          description: Number of heads per row (discount factors).
        horizon:
          type: integer
          minimum: 1
        precision:
          type: number
          exclusiveMinimum: 0
          exclusiveMaximum: 1
          description: The stated relative precision ε of the heads.
        timeline_source:
          const: network
          description: Values and timelines come from the network's heads through the fit of reference §2.8.
        has_model:
          const: false
          description: A model library has no MDP (no rollouts).
        default_k:
          type: integer
          minimum: 1
          maximum: 1000
        max_k:
          type: integer
          minimum: 1
          maximum: 1000

    AnyLibrarySummary:
      oneOf:
        - $ref: '#/components/schemas/LibrarySummary'
        - $ref: '#/components/schemas/ModelLibrarySummary'

    Model:
      type: object
      description: |
        An MDP document (docs/reference.md §4), free-form here: a gridworld has a `gridworld` object with
        `map` (rows of `.` free, `#` wall, `S` start, any other character a reward key),
        `rewards` (key → reward), `slip` and `step_reward`; a general MDP has `actions`,
        `start`, `transitions` and perhaps `policies`.
    LibrarySummary:
      type: object
      required: [id, name, states, policies, actions, gammas, horizon, timeline_source, has_model, default_k, max_k, version, learning]
      additionalProperties: false
      properties:
        id:
          type: string
          minLength: 1
          description: The library's id (its file stem).
        name:
          type: string
          description: The file's `name`.
        states:
          type: integer
          minimum: 1
          description: Number of states.
        policies:
          type: array
          minItems: 1
          items:
            type: string
          description: Policy names, in library order.
        actions:
          type: array
          items:
            type: string
          description: Action names.
        gammas:
          type: integer
          minimum: 1
          description: Number of discount factors the values were sampled at.
        horizon:
          type: integer
          minimum: 1
          description: H, the timeline range.
        timeline_source:
          enum: [exact, laplace]
          description: '`exact`: stored timelines; `laplace`: timelines obtained by inverting the values.'
        has_model:
          type: boolean
          description: Whether the library has a model (rollouts need one).
        default_k:
          $ref: '#/components/schemas/K'
        max_k:
          type: integer
          minimum: 1
          maximum: 1000
          description: The largest k answered (1000 for exact libraries).
        version:
          type: integer
          minimum: 0
          description: The version in service (0 as loaded; 1, 2, … as learning publishes).
        learning:
          description: For a library that learns while serving, where its log stands; null otherwise.
          oneOf:
            - type: 'null'
            - $ref: '#/components/schemas/LearningState'

    LearningState:
      type: object
      required: [transitions_applied, last_sequence, version_sequence, log]
      additionalProperties: false
      properties:
        transitions_applied:
          type: integer
          minimum: 0
          description: Transitions of the log applied to the estimate.
        last_sequence:
          type: integer
          minimum: 0
          description: The last sequence number known to be in the log.
        version_sequence:
          type: integer
          minimum: 0
          description: The sequence number the version in service was made at.
        log:
          enum: [embedded, nats]
          description: Where the log is kept.

    Transition:
      type: object
      required: [s, a, r, s2, done]
      additionalProperties: false
      properties:
        s:
          $ref: '#/components/schemas/State'
        a:
          description: The action taken, by name or index.
          type: [string, integer]
        r:
          type: number
          description: The reward (finite; within `--reward-bound` when the server sets one).
        s2:
          $ref: '#/components/schemas/State'
        done:
          type: boolean
          description: Whether the episode ended with this transition.
        prob:
          type: number
          exclusiveMinimum: 0
          maximum: 1
          description: The probability the behaviour policy gave `a` at `s` (off-policy weights of stochastic policies).

    TransitionsRequest:
      type: object
      required: [transitions]
      additionalProperties: false
      properties:
        transitions:
          type: array
          minItems: 1
          maxItems: 10000
          items:
            $ref: '#/components/schemas/Transition'

    TransitionsAccepted:
      type: object
      required: [accepted, sequence]
      additionalProperties: false
      properties:
        accepted:
          type: integer
          minimum: 1
          description: How many transitions the batch held.
        sequence:
          type: integer
          minimum: 1
          description: The sequence number of its last transition in the library's log (its first is sequence − accepted + 1).

    LibraryList:
      type: object
      required: [libraries]
      additionalProperties: false
      properties:
        libraries:
          type: array
          items:
            $ref: '#/components/schemas/AnyLibrarySummary'

    Timeline:
      type: object
      required: [state, policy, k, tau, g]
      additionalProperties: false
      properties:
        state:
          type: string
          description: The state's label.
        policy:
          type: string
        k:
          $ref: '#/components/schemas/K'
        tau:
          type: array
          minItems: 1
          items:
            type: number
            exclusiveMinimum: 0
          description: τ* (Post-k) or τ = 1..H (`k = exact`), increasing.
        g:
          type: array
          minItems: 1
          items:
            type: number
          description: The timeline at each `tau`.
        error_bound:
          description: |
            Laplace-only libraries (Post-k timelines): every point of `g` is within
            `error_bound · Σ_τ |g(τ)|` of g̃_k(τ*) for samples good to the library's precision
            (the fit of Φ_k(·, τ*), its residual at every τ plus ε·Σ|c|; reference §7.11).
          type: number
          minimum: 0

    EpisodeCreateRequest:
      type: object
      required: [state, discount]
      properties:
        state:
          $ref: '#/components/schemas/State'
        discount:
          $ref: '#/components/schemas/Discount'
        k:
          $ref: '#/components/schemas/K'

    Episode:
      type: object
      required: [episode, t, decision]
      additionalProperties: false
      properties:
        episode:
          $ref: '#/components/schemas/EpisodeId'
        t:
          type: integer
          minimum: 0
          description: The step the decision is for.
        decision:
          $ref: '#/components/schemas/AnyDecision'

    EpisodeCreateResponse:
      allOf:
        - $ref: '#/components/schemas/Episode'
        - properties:
            t:
              const: 0

    EpisodeStepRequest:
      type: object
      required: [state]
      properties:
        state:
          $ref: '#/components/schemas/State'

    EpisodeStepResponse:
      allOf:
        - $ref: '#/components/schemas/Episode'
        - properties:
            t:
              minimum: 1

    RolloutRequest:
      type: object
      required: [state, discount]
      properties:
        state:
          $ref: '#/components/schemas/State'
        discount:
          $ref: '#/components/schemas/Discount'
        k:
          $ref: '#/components/schemas/K'
        max_steps:
          type: integer
          minimum: 0
          maximum: 100000
          description: |
            The most steps to take (0 takes none). Default: a horizon's steps, a window's end, a deadline, else the library's
            horizon H (at most 100 000).
        seed:
          type: integer
          minimum: 0
          default: 0
          description: Makes a run reproducible (within one implementation).

    RolloutStep:
      type: object
      required: [t, state, policy, action, reward]
      additionalProperties: false
      properties:
        t:
          type: integer
          minimum: 0
        state:
          type: string
          description: The state's label at step t.
        policy:
          type: string
          description: The policy selected at step t.
        action:
          type: string
          description: The action taken.
        reward:
          type: number
          description: The reward of the transition.

    Rollout:
      type: object
      required: [steps, total_reward, terminated, final_state]
      additionalProperties: false
      properties:
        steps:
          type: array
          items:
            $ref: '#/components/schemas/RolloutStep'
        total_reward:
          type: number
        terminated:
          type: boolean
          description: Whether the run reached a terminal state.
        final_state:
          type: string
          description: The state's label where the run stopped.
