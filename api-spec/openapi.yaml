openapi: 3.1.0
info:
  title: Convoy fleet server API
  description: 'REST/JSON API of the Convoy fleet-control server (prefix /api/v1). Errors are JSON `{"error": code, "message": text}`. The telemetry WebSocket (`GET /api/v1/telemetry`) is described in asyncapi.yaml.'
  license:
    name: MIT
  version: 0.1.0
paths:
  /api/v1/camera:
    get:
      tags:
      - camera
      summary: Upgrades to the camera WebSocket.
      operationId: camera
      responses:
        '101':
          description: Switching to the WebSocket protocol; each binary message is one JPEG frame of the overlaid camera image
        '400':
          description: Not a WebSocket upgrade request
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: Too many camera clients (`[limits] max_camera_clients`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/estop:
    post:
      tags:
      - system
      summary: |-
        Emergency stop: every robot commanded to zero now; running formations paused. They stay
        paused after the e-stop is cleared, until `POST /resume-all` (or a resume each).
      operationId: estop
      responses:
        '200':
          description: E-stop engaged (as read after the command)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/EstopStatus'
        '400':
          description: Malformed request
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/estop/clear:
    post:
      tags:
      - system
      summary: |-
        Clears the emergency stop. Nothing starts moving: formations the e-stop paused stay paused
        (listed in `paused_formations`) until `POST /resume-all` or a resume each.
      operationId: estop_clear
      responses:
        '200':
          description: E-stop cleared (as read after the command)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/EstopStatus'
        '400':
          description: Malformed request
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/events:
    get:
      tags:
      - telemetry
      summary: |-
        The event log, oldest first: the newest `limit` entries, or with `since` the first `limit`
        after that id; filtered by `kind` and `task`. Bounded (the newest 10 000 entries are
        kept) and kept across restarts.
      operationId: list_events
      parameters:
      - name: since
        in: query
        description: |-
          Only entries after this log id (the `id` of the last entry read), oldest first.
          Without it: the newest entries.
        required: false
        schema:
          type: integer
          format: int64
          minimum: 0
      - name: kind
        in: query
        description: |-
          Only these kinds, comma-separated (`fault,aborted`): `started`, `paused`, `resumed`,
          `waypoint_reached`, `completed`, `aborted`, `fault`, `recovered`, `task_changed`,
          `estop_engaged`, `estop_cleared`.
        required: false
        schema:
          type: string
          pattern: ^\s*(started|paused|resumed|waypoint_reached|completed|aborted|fault|recovered|task_changed|estop_engaged|estop_cleared)?\s*(,\s*(started|paused|resumed|waypoint_reached|completed|aborted|fault|recovered|task_changed|estop_engaged|estop_cleared)?\s*)*$
      - name: task
        in: query
        description: Only entries concerning this task (its state changes and its formations' events).
        required: false
        schema:
          type: integer
          format: int64
          minimum: 0
      - name: limit
        in: query
        description: At most this many entries (default 100).
        required: false
        schema:
          type: integer
          format: int64
          maximum: 1000
          minimum: 1
      responses:
        '200':
          description: Logged events, oldest first
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/LoggedEvent'
        '400':
          description: Malformed query (`invalid_query`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Unknown event kind (`unknown_kind`) limit outside 1–1000 (`invalid_limit`), or a `task`/`since` id above 2^63 − 1 (`invalid_id`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database could not be read
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/formations:
    get:
      tags:
      - formations
      summary: Every formation.
      operationId: list_formations
      responses:
        '200':
          description: Formations
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/FormationView'
    post:
      tags:
      - formations
      summary: Creates a formation on a reserved route (members leader first).
      operationId: create_formation
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/FormationRequest'
        required: true
      responses:
        '201':
          description: The formation, state `created`
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/FormationView'
        '400':
          description: Malformed JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such route
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: Route in use or robot busy
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: Body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Not JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: A robot the fleet does not have (`unknown_robot`) or only observes (`robot_observed_only`); invalid members, links or gains
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the formation (nothing created)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/formations/{id}:
    get:
      tags:
      - formations
      summary: 'One formation: state, progress, errors.'
      operationId: get_formation
      parameters:
      - name: id
        in: path
        description: Formation id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: The formation
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/FormationView'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such formation
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/formations/{id}/abort:
    post:
      tags:
      - formations
      summary: Aborts a formation for good; its robots are freed and its route released.
      operationId: abort_formation
      parameters:
      - name: id
        in: path
        description: Formation id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: Aborted
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/FormationView'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such formation
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: Not allowed in the formation's state (or e-stop engaged)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the change (nothing changed)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/formations/{id}/pause:
    post:
      tags:
      - formations
      summary: 'Pauses a running formation: its robots stop.'
      operationId: pause_formation
      parameters:
      - name: id
        in: path
        description: Formation id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: Paused
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/FormationView'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such formation
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: Not allowed in the formation's state (or e-stop engaged)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the change (nothing changed)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/formations/{id}/resume:
    post:
      tags:
      - formations
      summary: Resumes a paused formation.
      operationId: resume_formation
      parameters:
      - name: id
        in: path
        description: Formation id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: Resumed (state `running`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/FormationView'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such formation
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: Not allowed in the formation's state (or e-stop engaged)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the change (nothing changed)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/formations/{id}/start:
    post:
      tags:
      - formations
      summary: Starts a created formation.
      operationId: start_formation
      parameters:
      - name: id
        in: path
        description: Formation id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: Started (state `running`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/FormationView'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such formation
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: Not allowed in the formation's state (or e-stop engaged)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the change (nothing changed)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/health:
    get:
      tags:
      - system
      summary: Liveness and a few counters.
      operationId: health
      responses:
        '200':
          description: The server is running
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /api/v1/map:
    get:
      tags:
      - map
      summary: The map in use.
      operationId: get_map
      responses:
        '200':
          description: The map in use
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/MapView'
    put:
      tags:
      - map
      summary: Replaces the map (releases every route); 409 while a formation is active.
      operationId: put_map
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/MapView'
        required: true
      responses:
        '200':
          description: The new map
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/MapView'
        '400':
          description: Malformed JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: A formation is active
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: Body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Not JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Invalid map, or larger than the server's `[limits]` (`map_too_large`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the map (the old one stays)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/maps:
    get:
      tags:
      - map
      summary: The maps shipped with the server.
      operationId: list_maps
      responses:
        '200':
          description: Shipped maps
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/ShippedMap'
  /api/v1/metrics:
    get:
      tags:
      - system
      summary: |-
        Timing of the control loop (tick period, pose age at use, tick to serial write) and of
        the camera (ArUco detection per frame): count, p50, p99 and maximum over the newest
        samples.
      operationId: metrics
      responses:
        '200':
          description: Loop and camera timing
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/MetricsView'
  /api/v1/openapi.json:
    get:
      tags:
      - system
      summary: |-
        This API's OpenAPI document (as committed in `api-spec/openapi.yaml`), e.g. for clients
        that take their input limits from it.
      operationId: openapi_document
      responses:
        '200':
          description: The OpenAPI 3.1 document
          content:
            application/json:
              schema:
                type: object
  /api/v1/resume-all:
    post:
      tags:
      - system
      summary: |-
        Resumes every formation the e-stop paused (those still paused) and the tasks on them.
        Formations an operator paused stay paused. Refused while the e-stop is engaged.
      operationId: resume_all
      responses:
        '200':
          description: What was resumed (empty lists if nothing waited)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ResumeAll'
        '400':
          description: Malformed request
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: The e-stop is engaged (`estop_engaged`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take a resume (that formation and the rest stay paused)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/robots:
    get:
      tags:
      - robots
      summary: |-
        Every robot: link state, pose, pose age, v, ω, wheel speeds, formation, and its status
        (`estopped` > `offline` > `lost` > `blocked` > `yielding` / `parking` > `driving` >
        `assigned` > `idle`: the first that holds) with the reason.
      operationId: list_robots
      responses:
        '200':
          description: Robots
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/RobotView'
  /api/v1/robots/{id}:
    get:
      tags:
      - robots
      summary: One robot, with its status and the reason.
      operationId: get_robot
      parameters:
      - name: id
        in: path
        description: Robot id
        required: true
        schema:
          type: integer
          format: int32
          minimum: 0
      responses:
        '200':
          description: The robot
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RobotView'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such robot
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/routes:
    get:
      tags:
      - routes
      summary: Every reserved route.
      operationId: list_routes
      responses:
        '200':
          description: Reserved routes
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/RouteView'
    post:
      tags:
      - routes
      summary: Plans and reserves a route (reserved cells of other routes are obstacles).
      operationId: create_route
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/RouteRequest'
        required: true
      responses:
        '201':
          description: The reserved route
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RouteView'
        '400':
          description: Malformed JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: Start or goal already reserved
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: Body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Not JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: No path (`no_path`), a cell outside the map (`cell_outside_map`) or blocked (`cell_blocked`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the route (nothing reserved)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/routes/preview:
    post:
      tags:
      - routes
      summary: |-
        Plans a route as `POST /routes` would now (reserved cells of other routes are obstacles)
        and reserves nothing: a dry run, e.g. to show the route before submitting a task.
      operationId: preview_route
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/RouteRequest'
        required: true
      responses:
        '200':
          description: The route as it would be planned (not reserved)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RoutePreview'
        '400':
          description: Malformed JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: Start or goal reserved by another route
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: Body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Not JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: No path (`no_path`), a cell outside the map (`cell_outside_map`) or blocked (`cell_blocked`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/routes/{id}:
    get:
      tags:
      - routes
      summary: One route.
      operationId: get_route
      parameters:
      - name: id
        in: path
        description: Route id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: The route
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RouteView'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such route
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
    delete:
      tags:
      - routes
      summary: Releases a route's reservation; 409 while a formation uses it.
      operationId: delete_route
      parameters:
      - name: id
        in: path
        description: Route id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '204':
          description: Released
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such route
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: In use by a formation
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the release (still reserved)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs:
    get:
      tags:
      - runs
      summary: |-
        The recorded formation runs, by id, filtered by `state`, `robot` and `task`, paged with
        `limit` and `cursor`.
      operationId: list_runs
      parameters:
      - name: state
        in: query
        description: |-
          Only runs in these states, comma-separated: `recording`, `completed`, `aborted`,
          `interrupted`.
        required: false
        schema:
          type: string
          pattern: ^\s*(recording|completed|aborted|interrupted)?\s*(,\s*(recording|completed|aborted|interrupted)?\s*)*$
      - name: robot
        in: query
        description: Only runs this robot drove in.
        required: false
        schema:
          type: integer
          format: int64
          maximum: 4294967295
          minimum: 0
      - name: task
        in: query
        description: Only the runs of this task (an id, at most 2^63 − 1).
        required: false
        schema:
          $ref: '#/components/schemas/u64'
      - name: limit
        in: query
        description: |-
          At most this many runs (default: all that match); more are behind `Link` /
          `Next-Cursor`, as for `GET /tasks`.
        required: false
        schema:
          type: integer
          format: int64
          maximum: 1000
          minimum: 1
      - name: cursor
        in: query
        description: |-
          The runs after this one: the `Next-Cursor` of the page before (a run id, at most
          2^63 − 1).
        required: false
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: 'Run summaries, by id; with more to come, headers `Link: <…>; rel="next"` and `Next-Cursor`'
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/RunSummary'
        '400':
          description: Malformed query (`invalid_query`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Unknown state (`unknown_state`), a limit outside 1–1000 (`invalid_limit`), or a cursor or task id above 2^63 − 1 (`invalid_id`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database is unavailable
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs/{id}:
    get:
      tags:
      - runs
      summary: 'One run''s summary: completion time, RMS errors, minimum pair distance, faults, plot names.'
      operationId: get_run
      parameters:
      - name: id
        in: path
        description: Run id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: The run summary
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunSummary'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs/{id}/plots/{name}.png:
    get:
      tags:
      - runs
      summary: |-
        A plot of the run as PNG, drawn like `convoy experiment --out`: `paths`, `velocities`,
        `errors` or `wheels` (the names are listed in the run summary's `plots`).
      operationId: run_plot
      parameters:
      - name: id
        in: path
        description: Run id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      - name: name
        in: path
        description: paths, velocities, errors or wheels
        required: true
        schema:
          type: string
      responses:
        '200':
          description: PNG image
          content:
            image/png:
              schema:
                type: array
                items:
                  type: integer
                  format: int32
                  minimum: 0
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such run or plot name
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: No samples recorded yet
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/runs/{id}/telemetry.csv:
    get:
      tags:
      - runs
      summary: |-
        The run's signals as CSV, each column's unit in its header: `t [s]` (seconds since the
        run's first sample), then per robot `rN_x [m]`, `rN_y [m]`, `rN_theta [rad]`, the
        controller's `rN_v [m/s]` and `rN_omega [rad/s]`, the command after the safety stage
        `rN_v_safe [m/s]` and `rN_omega_safe [rad/s]`, `rN_e_x [m]`, `rN_e_y [m]`,
        `rN_e_theta [rad]`, and the wheel speeds sent `rN_w_l [rad/s]`, `rN_w_r [rad/s]` (what was
        flushed so far while recording). Sent as an attachment `convoy-run-ID.csv`.
      operationId: run_csv
      parameters:
      - name: id
        in: path
        description: Run id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: 'CSV, with `Content-Disposition: attachment; filename="convoy-run-ID.csv"`'
          content:
            text/csv:
              schema:
                type: string
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/sim/faults:
    post:
      tags:
      - sim
      summary: Injects a fault into the simulated warehouse.
      operationId: inject_fault
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/FaultRequest'
        required: true
      responses:
        '200':
          description: Fault applied
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/FaultAck'
        '400':
          description: Malformed JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: Missing or wrong bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: Not in simulated mode (`not_simulated`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: The simulator could not apply it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: Body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Not JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Invalid fault parameters (`invalid_fault`), or a robot the simulator does not have (`unknown_robot`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/tasks:
    get:
      tags:
      - tasks
      summary: |-
        The tasks, by id (submission order), filtered by `state` and `robot`, paged with `limit`
        and `cursor`.
      operationId: list_tasks
      parameters:
      - name: state
        in: query
        description: |-
          Only tasks in these states, comma-separated (`queued,running`): `queued`,
          `planning`, `running`, `paused`, `blocked`, `completed`, `failed`, `aborted`.
        required: false
        schema:
          type: string
          pattern: ^\s*(queued|planning|running|paused|blocked|completed|failed|aborted)?\s*(,\s*(queued|planning|running|paused|blocked|completed|failed|aborted)?\s*)*$
      - name: robot
        in: query
        description: Only tasks this robot drives (or was asked for by id).
        required: false
        schema:
          type: integer
          format: int64
          maximum: 4294967295
          minimum: 0
      - name: limit
        in: query
        description: |-
          At most this many tasks (default: all that match). When more follow, the `Link`
          header names the next page (`rel="next"`) and `Next-Cursor` gives its cursor.
        required: false
        schema:
          type: integer
          format: int64
          maximum: 1000
          minimum: 1
      - name: cursor
        in: query
        description: |-
          The tasks after this one: the `Next-Cursor` of the page before (a task id, at most
          2^63 − 1).
        required: false
        schema:
          $ref: '#/components/schemas/u64'
      responses:
        '200':
          description: 'Tasks, by id; with more to come, headers `Link: <…>; rel="next"` and `Next-Cursor`'
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/TaskView'
        '400':
          description: Malformed query (`invalid_query`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Unknown state (`unknown_state`), a limit outside 1–1000 (`invalid_limit`), or a cursor or task id above 2^63 − 1 (`invalid_id`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
    post:
      tags:
      - tasks
      summary: |-
        Submits a delivery task: `{from, to, robots: [ids] | count, topology?, offset_m?,
        return_trip, priority?}` (places are `[column, row]` or station names). Stored before the
        answer; starts when robots and cells allow (priority, then submission order). With an
        `Idempotency-Key`, a retry of the same request gets the same task back (200,
        `Idempotent-Replayed: true`) instead of creating a second one.
      operationId: submit_task
      parameters:
      - name: Idempotency-Key
        in: header
        description: 'Names this submission (1–255 visible ASCII characters, e.g. a UUID): a retried request with the same key and body gets the task the first one created; the same key with another body is refused (`idempotency_key_reused`). The key is kept with the task until it is pruned.'
        required: false
        schema:
          type:
          - string
          - 'null'
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/TaskSpec'
        required: true
      responses:
        '200':
          description: 'A retry: the task an earlier request with the same `Idempotency-Key` created, in its current state (header `Idempotent-Replayed: true`)'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TaskView'
        '201':
          description: Accepted (state `queued`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TaskView'
        '400':
          description: Malformed JSON, or a malformed `Idempotency-Key` (`invalid_idempotency_key`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: Body too large
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Not JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Unknown station or robot, blocked or outside cell, same pickup and drop-off, bad count or offset, no room for the robots outside the task to stand aside (`no_room_aside`), or an `Idempotency-Key` used before with another body (`idempotency_key_reused`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the task
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
    delete:
      tags:
      - tasks
      summary: |-
        Prunes finished tasks: deletes those that ended at least `ended_before_s` seconds ago,
        from the database and the listing (their recorded runs and events stay).
      operationId: prune_tasks
      parameters:
      - name: ended_before_s
        in: query
        description: |-
          Delete the tasks that ended (completed, failed or aborted) at least this many seconds
          ago; 0 deletes every ended task. Tasks that have not ended are never deleted.
        required: true
        schema:
          type: integer
          format: int64
          maximum: 4294967295
          minimum: 0
      responses:
        '200':
          description: The deleted tasks
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Pruned'
        '400':
          description: Missing, malformed or too large (above 4294967295) `ended_before_s` (`invalid_query`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the change (nothing deleted)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/tasks/{id}:
    get:
      tags:
      - tasks
      summary: 'One task: state, progress, timestamps, failure and wait reasons.'
      operationId: get_task
      parameters:
      - name: id
        in: path
        description: Task id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: The task
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TaskView'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such task
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/tasks/{id}/cancel:
    post:
      tags:
      - tasks
      summary: 'Cancels a task that has not ended: its robots stop, its reservation is released.'
      operationId: cancel_task
      parameters:
      - name: id
        in: path
        description: Task id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: Cancelled (state `aborted`)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TaskView'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such task
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: The task has already ended
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the change
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/tasks/{id}/resume:
    post:
      tags:
      - tasks
      summary: |-
        Resumes a paused task; one paused by a server restart is replanned from where its robots
        stand.
      operationId: resume_task
      parameters:
      - name: id
        in: path
        description: Task id
        required: true
        schema:
          type: integer
          format: int64
          minimum: 0
      responses:
        '200':
          description: Resumed (state `running`, or `queued` with a wait reason)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TaskView'
        '400':
          description: Malformed id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such task
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: Not paused, or e-stop engaged
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The database did not take the change
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /api/v1/telemetry:
    get:
      tags:
      - telemetry
      summary: Upgrades to the telemetry WebSocket.
      operationId: telemetry
      responses:
        '101':
          description: Switching to the WebSocket protocol; messages are described in api-spec/asyncapi.yaml
        '400':
          description: Not a WebSocket upgrade request
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
components:
  schemas:
    ConnectivityParam:
      type: string
      description: Search neighbourhood for route planning.
      enum:
      - four
      - eight
    Coupling:
      type: object
      description: Consensus coupling gains (thesis 4.4); both must be > 0.
      required:
      - c_x
      - c_y
      properties:
        c_x:
          type: number
          format: double
          description: C_x.
          exclusiveMinimum: 0
        c_y:
          type: number
          format: double
          description: C_y.
          exclusiveMinimum: 0
      additionalProperties: false
    Direction:
      type: string
      description: Which way a formation drives its route.
      enum:
      - forward
      - reverse
    ErrorBody:
      type: object
      description: The body of every error response.
      required:
      - error
      - message
      properties:
        error:
          type: string
          description: Machine-readable code, e.g. `not_found`, `no_path`, `route_in_use`, `invalid_json`.
        message:
          type: string
          description: Human-readable explanation.
    ErrorView:
      type: object
      description: 'The robot-frame tracking errors of the thesis (3.14): `e_x`, `e_y`, `e_θ`.'
      required:
      - x
      - y
      - theta
      properties:
        theta:
          type: number
          format: double
          description: Heading error e_θ, radians.
        x:
          type: number
          format: double
          description: Longitudinal error e_x, metres.
        y:
          type: number
          format: double
          description: Lateral error e_y, metres.
    EstopStatus:
      type: object
      description: The e-stop as read after a command (`POST /estop`, `POST /estop/clear`).
      required:
      - engaged
      - paused_formations
      properties:
        engaged:
          type: boolean
          description: Whether the emergency stop is engaged.
        paused_formations:
          type: array
          items:
            type: integer
            format: int64
            minimum: 0
          description: |-
            Formations the e-stop paused that are still paused, by id. Clearing the e-stop starts
            nothing: they wait for `POST /api/v1/resume-all` (or a resume each).
    Event:
      type: object
      description: A discrete event with its order number and time.
      required:
      - seq
      - t_s
      - event
      properties:
        event:
          $ref: '#/components/schemas/EventKind'
          description: What happened.
        seq:
          type: integer
          format: int64
          description: Event sequence number, increasing from 1.
          minimum: 0
        t_s:
          type: number
          format: double
          description: Seconds since the server started.
    EventKind:
      oneOf:
      - type: object
        description: A formation started driving.
        required:
        - formation_id
        - kind
        properties:
          formation_id:
            type: integer
            format: int64
            description: Formation id.
            minimum: 0
          kind:
            type: string
            enum:
            - started
      - type: object
        description: A formation was paused.
        required:
        - formation_id
        - kind
        properties:
          formation_id:
            type: integer
            format: int64
            description: Formation id.
            minimum: 0
          kind:
            type: string
            enum:
            - paused
      - type: object
        description: A paused formation resumed.
        required:
        - formation_id
        - kind
        properties:
          formation_id:
            type: integer
            format: int64
            description: Formation id.
            minimum: 0
          kind:
            type: string
            enum:
            - resumed
      - type: object
        description: The leader reached a route point.
        required:
        - formation_id
        - index
        - count
        - kind
        properties:
          count:
            type: integer
            description: Number of route points.
            minimum: 0
          formation_id:
            type: integer
            format: int64
            description: Formation id.
            minimum: 0
          index:
            type: integer
            description: Index of the point reached.
            minimum: 0
          kind:
            type: string
            enum:
            - waypoint_reached
      - type: object
        description: The formation reached the end of its route.
        required:
        - formation_id
        - duration_s
        - kind
        properties:
          duration_s:
            type: number
            format: double
            description: Seconds from start to completion (pauses included).
          formation_id:
            type: integer
            format: int64
            description: Formation id.
            minimum: 0
          kind:
            type: string
            enum:
            - completed
      - type: object
        description: A formation was aborted.
        required:
        - formation_id
        - reason
        - kind
        properties:
          formation_id:
            type: integer
            format: int64
            description: Formation id.
            minimum: 0
          kind:
            type: string
            enum:
            - aborted
          reason:
            type: string
            description: Why.
      - type: object
        description: Something went wrong with a robot or a formation.
        required:
        - code
        - message
        - kind
        properties:
          code:
            $ref: '#/components/schemas/FaultCode'
            description: Machine-readable code.
          formation_id:
            type:
            - integer
            - 'null'
            format: int64
            description: The formation concerned, if any.
            minimum: 0
          kind:
            type: string
            enum:
            - fault
          message:
            type: string
            description: Human-readable explanation.
          robot_id:
            type:
            - integer
            - 'null'
            format: int32
            description: The robot concerned, if any.
            minimum: 0
      - type: object
        description: A fault condition ended (pose fresh again, link back online).
        required:
        - code
        - robot_id
        - kind
        properties:
          code:
            $ref: '#/components/schemas/FaultCode'
            description: Machine-readable code of the fault that ended.
          kind:
            type: string
            enum:
            - recovered
          robot_id:
            type: integer
            format: int32
            description: The robot concerned.
            minimum: 0
      - type: object
        description: A task changed state (queued, planning, running, paused, completed, failed, aborted).
        required:
        - task_id
        - state
        - kind
        properties:
          kind:
            type: string
            enum:
            - task_changed
          message:
            type:
            - string
            - 'null'
            description: Why (wait, pause or failure reason), when there is one.
          state:
            $ref: '#/components/schemas/TaskState'
            description: Its new state.
          task_id:
            type: integer
            format: int64
            description: Task id.
            minimum: 0
      - type: object
        description: 'The emergency stop was engaged: every robot commanded to zero.'
        required:
        - kind
        properties:
          kind:
            type: string
            enum:
            - estop_engaged
      - type: object
        description: The emergency stop was cleared.
        required:
        - kind
        properties:
          kind:
            type: string
            enum:
            - estop_cleared
      description: What happened, in a discrete event.
    FaultAck:
      type: object
      description: The answer to an injected fault.
      required:
      - kind
      properties:
        duration_s:
          type:
          - number
          - 'null'
          format: double
          description: Seconds until the fault ends by itself, if timed.
        kind:
          type: string
          description: The fault kind applied, e.g. `hide_marker`.
        robot_id:
          type:
          - integer
          - 'null'
          format: int32
          description: The robot concerned, if any.
          minimum: 0
    FaultCode:
      type: string
      description: What kind of fault a [`EventKind::Fault`] reports (and a [`EventKind::Recovered`] ends).
      enum:
      - pose_stale
      - link_offline
      - collision_guard
      - formation_blocked
    FaultRequest:
      oneOf:
      - type: object
        description: Hide a robot's marker from the camera for `duration_s` seconds.
        required:
        - robot_id
        - duration_s
        - kind
        properties:
          duration_s:
            type: number
            format: double
            description: Seconds, (0, 600].
            maximum: 600
            exclusiveMinimum: 0
          kind:
            type: string
            enum:
            - hide_marker
          robot_id:
            type: integer
            format: int32
            description: Robot id.
            minimum: 0
        additionalProperties: false
      - type: object
        description: Black out a rectangle of the camera image for `duration_s` seconds.
        required:
        - x
        - y
        - width
        - height
        - duration_s
        - kind
        properties:
          duration_s:
            type: number
            format: double
            description: Seconds, (0, 600].
            maximum: 600
            exclusiveMinimum: 0
          height:
            type: integer
            format: int32
            description: Height, pixels (> 0).
            maximum: 8192
            minimum: 1
          kind:
            type: string
            enum:
            - occlude
          width:
            type: integer
            format: int32
            description: Width, pixels (> 0).
            maximum: 8192
            minimum: 1
          x:
            type: integer
            format: int32
            description: Left column, pixels.
            maximum: 8192
            minimum: -8192
          y:
            type: integer
            format: int32
            description: Top row, pixels.
            maximum: 8192
            minimum: -8192
        additionalProperties: false
      - type: object
        description: Freeze the camera (the same old image, every pose ages) for `duration_s` seconds.
        required:
        - duration_s
        - kind
        properties:
          duration_s:
            type: number
            format: double
            description: Seconds, (0, 600].
            maximum: 600
            exclusiveMinimum: 0
          kind:
            type: string
            enum:
            - freeze_camera
        additionalProperties: false
      - type: object
        description: Cut a robot's serial link (the port vanishes); restored after `duration_s` if given.
        required:
        - robot_id
        - kind
        properties:
          duration_s:
            type:
            - number
            - 'null'
            format: double
            description: Seconds until the port returns by itself, (0, 600]; absent = until `restore_link`.
            maximum: 600
            exclusiveMinimum: 0
          kind:
            type: string
            enum:
            - cut_link
          robot_id:
            type: integer
            format: int32
            description: Robot id.
            minimum: 0
        additionalProperties: false
      - type: object
        description: Restore a cut serial link (the port returns).
        required:
        - robot_id
        - kind
        properties:
          kind:
            type: string
            enum:
            - restore_link
          robot_id:
            type: integer
            format: int32
            description: Robot id.
            minimum: 0
        additionalProperties: false
      - type: object
        description: Gaussian noise on a robot's marker pose as the camera sees it, for `duration_s`.
        required:
        - robot_id
        - sigma_m
        - duration_s
        - kind
        properties:
          duration_s:
            type: number
            format: double
            description: Seconds, (0, 600].
            maximum: 600
            exclusiveMinimum: 0
          kind:
            type: string
            enum:
            - pose_noise
          robot_id:
            type: integer
            format: int32
            description: Robot id.
            minimum: 0
          sigma_m:
            type: number
            format: double
            description: Standard deviation of x and y, metres, [0, 0.5].
            maximum: 0.5
            minimum: 0
          sigma_rad:
            type: number
            format: double
            description: Standard deviation of the heading, radians, [0, 1]; default 0.
            maximum: 1
            minimum: 0
        additionalProperties: false
      - type: object
        description: Push a robot by `(dx, dy)` metres in the simulated world (|dx|, |dy| ≤ 1).
        required:
        - robot_id
        - dx
        - dy
        - kind
        properties:
          dx:
            type: number
            format: double
            description: Shift along x, metres.
            maximum: 1
            minimum: -1
          dy:
            type: number
            format: double
            description: Shift along y, metres.
            maximum: 1
            minimum: -1
          kind:
            type: string
            enum:
            - push
          robot_id:
            type: integer
            format: int32
            description: Robot id.
            minimum: 0
        additionalProperties: false
      - type: object
        description: End every camera fault now (links stay as they are).
        required:
        - kind
        properties:
          kind:
            type: string
            enum:
            - clear
      description: A fault to inject, tagged by `kind`.
    FormationProgress:
      type: object
      description: Progress of a formation in a telemetry frame.
      required:
      - id
      - state
      - waypoint_index
      - waypoint_count
      - progress
      - elapsed_s
      properties:
        elapsed_s:
          type: number
          format: double
          description: Seconds spent running so far.
        id:
          type: integer
          format: int64
          description: Formation id.
          minimum: 0
        progress:
          type: number
          format: double
          description: Fraction of route points reached, 0..1.
        state:
          $ref: '#/components/schemas/FormationState'
          description: Life-cycle state.
        waypoint_count:
          type: integer
          description: Number of route points.
          minimum: 0
        waypoint_index:
          type: integer
          description: Index of the route point the leader is regulating to.
          minimum: 0
    FormationRequest:
      type: object
      description: '`POST /formations`.'
      required:
      - route_id
      - members
      properties:
        coupling:
          oneOf:
          - $ref: '#/components/schemas/Coupling'
            description: Coupling gains; default the thesis's experiment-1 coupling.
          - type: 'null'
        direction:
          oneOf:
          - $ref: '#/components/schemas/Direction'
            description: Direction along the route (default forward).
          - type: 'null'
        links:
          type:
          - array
          - 'null'
          items:
            type: array
            items:
              type: integer
              format: int32
              minimum: 0
            maxItems: 2
            minItems: 2
          description: 'Explicit links `[from_robot, to_robot]`: `to` listens to `from`.'
        members:
          type: array
          items:
            $ref: '#/components/schemas/MemberRequest'
          description: Members, leader first.
          minItems: 1
        route_id:
          type: integer
          format: int64
          description: The reserved route to drive.
          minimum: 0
        tolerances:
          oneOf:
          - $ref: '#/components/schemas/Tolerances'
            description: Tolerances; default 0.10 m / 0.10 m (thesis).
          - type: 'null'
        topology:
          oneOf:
          - $ref: '#/components/schemas/Topology'
            description: Chain topology (default unidirectional); exclusive with `links`.
          - type: 'null'
      additionalProperties: false
    FormationState:
      type: string
      description: Life cycle of a formation.
      enum:
      - created
      - running
      - paused
      - completed
      - aborted
    FormationView:
      type: object
      description: A formation.
      required:
      - id
      - route_id
      - state
      - members
      - links
      - coupling
      - tolerances
      - direction
      - waypoint_index
      - waypoint_count
      - progress
      - elapsed_s
      - safety
      properties:
        blocked:
          type:
          - string
          - 'null'
          description: |-
            Why it makes no progress: the progress watchdog fired (its members gained no distance
            along the route for the stall timeout), or the collision guard paused it.
        coupling:
          $ref: '#/components/schemas/Coupling'
          description: Coupling gains.
        direction:
          $ref: '#/components/schemas/Direction'
          description: Direction along the route.
        elapsed_s:
          type: number
          format: double
          description: Seconds spent since start (0 before).
        id:
          type: integer
          format: int64
          description: Formation id.
          minimum: 0
        links:
          type: array
          items:
            type: array
            items:
              type: integer
              format: int32
              minimum: 0
          description: Links `[from_robot, to_robot]`.
        members:
          type: array
          items:
            $ref: '#/components/schemas/MemberView'
          description: Members, leader first.
        paused_for:
          type:
          - string
          - 'null'
          description: |-
            Why the fleet paused it by itself, while it stays paused: a member unseen by the
            camera or with its link offline (`control.resume_when_seen = false`).
        progress:
          type: number
          format: double
          description: Fraction of route points reached, 0..1.
        reason:
          type:
          - string
          - 'null'
          description: Why the formation ended, when aborted.
        route_id:
          type: integer
          format: int64
          description: The route it drives.
          minimum: 0
        safety:
          $ref: '#/components/schemas/SafetyCounters'
          description: Collision-guard trips and safety-filter interventions of its members.
        state:
          $ref: '#/components/schemas/FormationState'
          description: Life-cycle state.
        tolerances:
          $ref: '#/components/schemas/Tolerances'
          description: Tolerances.
        waypoint_count:
          type: integer
          description: Number of route points.
          minimum: 0
        waypoint_index:
          type: integer
          description: Route point the leader regulates to.
          minimum: 0
    Gains:
      type: object
      description: Regulation gains of one robot (thesis 3.11/3.12, 4.2/4.3); all must be > 0.
      required:
      - k_x
      - k_y
      - k_theta
      properties:
        k_theta:
          type: number
          format: double
          description: k_θ.
          exclusiveMinimum: 0
        k_x:
          type: number
          format: double
          description: k_x.
          exclusiveMinimum: 0
        k_y:
          type: number
          format: double
          description: k_y.
          exclusiveMinimum: 0
      additionalProperties: false
    Health:
      type: object
      description: '`GET /health`.'
      required:
      - status
      - version
      - simulated
      - uptime_s
      - ticks
      - estop
      properties:
        estop:
          type: boolean
          description: Whether the emergency stop is engaged.
        simulated:
          type: boolean
          description: Whether the embedded simulator drives the robots.
        status:
          type: string
          description: Always `ok` when the server answers.
        ticks:
          type: integer
          format: int64
          description: Control ticks run.
          minimum: 0
        uptime_s:
          type: number
          format: double
          description: Seconds since start.
        version:
          type: string
          description: Crate version.
    HeuristicParam:
      type: string
      description: A* heuristic.
      enum:
      - manhattan
      - euclidean
      - octile
    LaggedStream:
      type: string
      description: Which stream a `lagged` message is about.
      enum:
      - telemetry
      - events
    LinkStateView:
      type: string
      description: State of a robot's serial link.
      enum:
      - online
      - offline
    LoggedEvent:
      type: object
      description: One entry of the event log.
      required:
      - id
      - at_ms
      - seq
      - t_s
      - event
      properties:
        at_ms:
          type: integer
          format: int64
          description: When it was logged, ms since the Unix epoch.
          minimum: 0
        event:
          $ref: '#/components/schemas/EventKind'
          description: What happened.
        id:
          type: integer
          format: int64
          description: |-
            Position in the log: increasing, never reused, kept across restarts. Pass the last one
            read as `since` to read what came after it.
          minimum: 0
        seq:
          type: integer
          format: int64
          description: |-
            The event's sequence number in the server run that emitted it (`seq` on the
            WebSocket; starts again from 1 after a restart).
          minimum: 0
        t_s:
          type: number
          format: double
          description: Seconds since that server run started (`t_s` on the WebSocket).
        task_id:
          type:
          - integer
          - 'null'
          format: int64
          description: 'The task concerned: named by the event, or the task of the event''s formation.'
          minimum: 0
    MapView:
      type: object
      description: 'A map as JSON: MovingAI-style rows (`.` free, `@` blocked) plus its metric placement.'
      required:
      - name
      - width
      - height
      - cell_size_m
      - rows
      properties:
        cell_size_m:
          type: number
          format: double
          description: Side of one cell, metres.
          exclusiveMinimum: 0
        height:
          type: integer
          format: int32
          description: Height in cells (rows).
          maximum: 1024
          minimum: 1
        name:
          type: string
          description: Map name.
        origin_m:
          type: array
          items:
            type: number
            format: double
          description: World position of the map's lower-left corner, metres `[x, y]`.
          maxItems: 2
          minItems: 2
        parking:
          type: array
          items:
            type: string
          description: |-
            Names of the stations that are parking places: robots whose task is over wait there,
            off the corridors.
        rows:
          type: array
          items:
            type: string
          description: One string per row, top row first; `.` free, `@` (or `T`, `O`, `W`) blocked.
          maxItems: 1024
          minItems: 1
        stations:
          type: object
          description: 'Named stations: name → `[column, row]`.'
          additionalProperties:
            type: array
            items:
              type: integer
              format: int32
              minimum: 0
          propertyNames:
            type: string
        width:
          type: integer
          format: int32
          description: Width in cells (columns).
          maximum: 1024
          minimum: 1
      additionalProperties: false
    MemberRequest:
      type: object
      description: One member of a formation request.
      required:
      - robot_id
      properties:
        gains:
          oneOf:
          - $ref: '#/components/schemas/Gains'
            description: 'Gains; default: the thesis''s experiment-1 gains.'
          - type: 'null'
        offset_m:
          type: number
          format: double
          description: Longitudinal offset Δ relative to the route, metres (> 0 ahead, < 0 behind).
        robot_id:
          type: integer
          format: int32
          description: Robot id.
          minimum: 0
      additionalProperties: false
    MemberView:
      type: object
      description: One member of a formation, as stored.
      required:
      - robot_id
      - offset_m
      - gains
      - error
      properties:
        error:
          $ref: '#/components/schemas/ErrorView'
          description: Latest tracking errors (3.14).
        gains:
          $ref: '#/components/schemas/Gains'
          description: Gains in use.
        offset_m:
          type: number
          format: double
          description: Longitudinal offset Δ, metres.
        robot_id:
          type: integer
          format: int32
          description: Robot id.
          minimum: 0
    MetricsView:
      type: object
      description: '`GET /metrics`: the control loop''s and the camera''s timing over their newest samples.'
      required:
      - tick_period
      - pose_age_at_use
      - tick_to_write
      - detect
      properties:
        detect:
          $ref: '#/components/schemas/TimingView'
          description: The capture thread's ArUco detection time per frame (the newest 1000 frames).
        pose_age_at_use:
          $ref: '#/components/schemas/TimingView'
          description: 'Age of each pose the controllers used: tick start − the frame''s capture instant.'
        tick_period:
          $ref: '#/components/schemas/TimingView'
          description: Time between consecutive control tick starts (the configured period when on time).
        tick_to_write:
          $ref: '#/components/schemas/TimingView'
          description: Tick start → last byte of that tick's wheel commands written (max over robots).
    PauseCause:
      type: string
      description: Why a running task was paused.
      enum:
      - operator
      - estop
      - restart
      - member_lost
    Phase:
      type: string
      description: One leg of a task's trip.
      enum:
      - to_pickup
      - to_dropoff
      - return
    Place:
      oneOf:
      - type: array
        items:
          type: integer
          format: int32
          minimum: 0
        description: 'A cell given as `[column, row]` (MovingAI order: row 0 at the top).'
        maxItems: 2
        minItems: 2
      - type: string
        description: A station name from the map's metadata sidecar.
      description: |-
        A place on the map: a cell `[column, row]` or the name of a station of the map in use.

        JSON: `[12, 3]` or `"dock-a"`.
    PoseView:
      type: object
      description: A planar pose in the world frame (metres, radians), as sent to clients.
      required:
      - x
      - y
      - theta
      properties:
        theta:
          type: number
          format: double
          description: Heading, radians in (-π, π], counter-clockwise from +x.
        x:
          type: number
          format: double
          description: Metres along the world x axis.
        y:
          type: number
          format: double
          description: Metres along the world y axis.
    Progress:
      type: object
      description: |-
        How far a task is: which phase, and how many of the phase's route points were reached.

        `current` always indexes a phase: once every phase is done it stays on the last one,
        with `done` set. `fraction` weights every phase equally (a phase counts `reached / total`
        of its share); it is a display figure, not a distance.
      required:
      - phases
      - current
      - reached
      - total
      - fraction
      properties:
        current:
          type: integer
          description: The phase being driven (the last one once `done`).
          minimum: 0
        done:
          type: boolean
          description: Whether every phase is done.
        fraction:
          type: number
          format: double
        phases:
          type: array
          items:
            $ref: '#/components/schemas/Phase'
        reached:
          type: integer
          minimum: 0
        total:
          type: integer
          minimum: 0
    Pruned:
      type: object
      description: What `DELETE /tasks` deleted.
      required:
      - pruned
      properties:
        pruned:
          type: array
          items:
            $ref: '#/components/schemas/u64'
          description: The ids of the deleted tasks (their runs and logged events are kept).
    ResumeAll:
      type: object
      description: What `POST /api/v1/resume-all` resumed.
      required:
      - formations
      - tasks
      properties:
        formations:
          type: array
          items:
            $ref: '#/components/schemas/FormationView'
          description: The formations resumed (state `running`), by id.
        tasks:
          type: array
          items:
            $ref: '#/components/schemas/TaskView'
          description: The tasks on them, resumed with them.
    RobotChoice:
      oneOf:
      - type: array
        items:
          type: integer
          format: int32
          minimum: 0
        description: 'These robots (order not significant: the server orders them along the route).'
        minItems: 1
        uniqueItems: true
      - type: integer
        description: This many free robots, chosen by the server.
        minimum: 1
      description: |-
        Which robots do the task: named robots, or a number of free robots the server chooses
        (the free robots nearest the pickup, see [`crate::task::select_nearest`]).

        JSON: `[1, 2]` (ids) or `2` (count).
    RobotRms:
      type: object
      description: RMS tracking errors of one robot over a run.
      required:
      - robot_id
      - e_x
      - e_y
      - e_theta
      properties:
        e_theta:
          type: number
          format: double
          description: RMS of e_θ, radians.
        e_x:
          type: number
          format: double
          description: RMS of e_x, metres.
        e_y:
          type: number
          format: double
          description: RMS of e_y, metres.
        robot_id:
          type: integer
          format: int32
          description: Robot id.
          minimum: 0
    RobotStatus:
      type: string
      description: |-
        What a robot is doing, or what keeps it from doing it: one status per robot. When several
        hold, the first in this order wins (see [`crate::fleet::status`]).
      enum:
      - estopped
      - observed
      - offline
      - lost
      - blocked
      - yielding
      - parking
      - driving
      - assigned
      - idle
    RobotTelemetry:
      type: object
      description: One robot in a telemetry frame.
      required:
      - id
      - marker_id
      - link
      - v
      - omega
      - error
      - wheels
      - saturated
      - status
      properties:
        error:
          $ref: '#/components/schemas/ErrorView'
          description: Tracking errors (3.14) of the robot's controller.
        formation_id:
          type:
          - integer
          - 'null'
          format: int64
          description: The formation the robot belongs to, if any.
          minimum: 0
        id:
          type: integer
          format: int32
          description: Robot id.
          minimum: 0
        link:
          $ref: '#/components/schemas/LinkStateView'
          description: Serial link state.
        marker_id:
          type: integer
          format: int32
          description: ArUco marker id.
          minimum: 0
        omega:
          type: number
          format: double
          description: Commanded angular speed ω, rad/s (after saturation).
        pose:
          oneOf:
          - $ref: '#/components/schemas/PoseView'
            description: Last observed pose, if the robot was ever seen.
          - type: 'null'
        pose_age_ms:
          type:
          - number
          - 'null'
          format: double
          description: Age of that pose when this frame was made, milliseconds.
        saturated:
          type: boolean
          description: Whether a wheel speed was clamped to the saturation limit this tick.
        status:
          $ref: '#/components/schemas/RobotStatus'
          description: What the robot is doing, or what keeps it from doing it.
        status_reason:
          type:
          - string
          - 'null'
          description: |-
            Why it has that status, in the operator's words ("pose 5.0 s old", "link offline",
            "moving out of the way of task 7"); absent for `idle`.
        v:
          type: number
          format: double
          description: Commanded linear speed v, m/s (after saturation).
        wheels:
          $ref: '#/components/schemas/WheelsView'
          description: Commanded wheel speeds, rad/s.
    RobotView:
      type: object
      description: A robot's state.
      required:
      - id
      - marker_id
      - link
      - v
      - omega
      - error
      - wheels
      - wheel_radius_m
      - wheel_base_m
      - max_wheel_speed_rad_s
      - safety
      - status
      properties:
        error:
          $ref: '#/components/schemas/ErrorView'
          description: Tracking errors (3.14).
        formation_id:
          type:
          - integer
          - 'null'
          format: int64
          description: Formation membership.
          minimum: 0
        id:
          type: integer
          format: int32
          description: Robot id.
          minimum: 0
        link:
          $ref: '#/components/schemas/LinkStateView'
          description: Serial link state.
        marker_id:
          type: integer
          format: int32
          description: ArUco marker id.
          minimum: 0
        max_wheel_speed_rad_s:
          type: number
          format: double
          description: Wheel speed limit, rad/s.
        omega:
          type: number
          format: double
          description: Commanded ω, rad/s.
        pose:
          oneOf:
          - $ref: '#/components/schemas/PoseView'
            description: Last observed pose.
          - type: 'null'
        pose_age_ms:
          type:
          - number
          - 'null'
          format: double
          description: Age of that pose, ms.
        safety:
          $ref: '#/components/schemas/SafetyCounters'
          description: Collision-guard trips and safety-filter interventions.
        serial:
          type:
          - string
          - 'null'
          description: Serial port path, when known.
        status:
          $ref: '#/components/schemas/RobotStatus'
          description: What the robot is doing, or what keeps it from doing it.
        status_reason:
          type:
          - string
          - 'null'
          description: |-
            Why it has that status, in the operator's words ("pose 5.0 s old", "link offline",
            "moving out of the way of task 7"); absent for `idle`.
        v:
          type: number
          format: double
          description: Commanded v, m/s.
        wheel_base_m:
          type: number
          format: double
          description: Wheel base L, m.
        wheel_radius_m:
          type: number
          format: double
          description: Wheel radius R, m.
        wheels:
          $ref: '#/components/schemas/WheelsView'
          description: Commanded wheel speeds, rad/s.
    RoutePreview:
      type: object
      description: A route as it would be planned now, not reserved (`POST /routes/preview`).
      required:
      - start
      - goal
      - cells
      - waypoints_m
      - cost
      properties:
        cells:
          type: array
          items:
            type: array
            items:
              type: integer
              format: int32
              minimum: 0
          description: The A* cells from start to goal (none of them reserved by the preview).
        cost:
          type: number
          format: double
          description: Path cost (cells moved; diagonals √2).
        goal:
          type: array
          items:
            type: integer
            format: int32
            minimum: 0
          description: Goal cell.
        start:
          type: array
          items:
            type: integer
            format: int32
            minimum: 0
          description: Start cell.
        waypoints_m:
          type: array
          items:
            type: array
            items:
              type: number
              format: double
          description: Corner-trimmed route points in metres `[x, y]` (thesis Algorithm 3).
    RouteRequest:
      type: object
      description: '`POST /routes`: plan and reserve a route (thesis Algorithm 2).'
      required:
      - start
      - goal
      properties:
        connectivity:
          oneOf:
          - $ref: '#/components/schemas/ConnectivityParam'
            description: '`four` (default) or `eight`.'
          - type: 'null'
        goal:
          $ref: '#/components/schemas/Place'
          description: 'Goal: a cell `[column, row]` or a station name.'
        heuristic:
          oneOf:
          - $ref: '#/components/schemas/HeuristicParam'
            description: Heuristic; default Manhattan for `four`, octile for `eight`.
          - type: 'null'
        start:
          $ref: '#/components/schemas/Place'
          description: 'Start: a cell `[column, row]` or a station name of the map in use.'
      additionalProperties: false
    RouteView:
      type: object
      description: A reserved route.
      required:
      - id
      - start
      - goal
      - cells
      - waypoints_m
      - cost
      properties:
        cells:
          type: array
          items:
            type: array
            items:
              type: integer
              format: int32
              minimum: 0
          description: The A* cells from start to goal, all reserved for this route.
        cost:
          type: number
          format: double
          description: Path cost (cells moved; diagonals √2).
        goal:
          type: array
          items:
            type: integer
            format: int32
            minimum: 0
          description: Goal cell.
        id:
          type: integer
          format: int64
          description: Route id.
          minimum: 0
        in_use_by:
          type:
          - integer
          - 'null'
          format: int64
          description: The formation currently driving (or about to drive) it, if any.
          minimum: 0
        start:
          type: array
          items:
            type: integer
            format: int32
            minimum: 0
          description: Start cell.
        waypoints_m:
          type: array
          items:
            type: array
            items:
              type: number
              format: double
          description: Corner-trimmed route points in metres `[x, y]` (thesis Algorithm 3).
    RunSummary:
      type: object
      description: A run's summary (`GET /api/v1/runs/{id}`).
      required:
      - id
      - formation_id
      - robots
      - state
      - started_ms
      - duration_s
      - samples
      - rms
      - faults
      - dropped_samples
      - route_m
      - plots
      properties:
        dropped_samples:
          type: integer
          format: int64
          description: Samples lost because the recorder fell behind (the control loop never waits).
          minimum: 0
        duration_s:
          type: number
          format: double
          description: 'Completion time: seconds from the first to the last recorded sample.'
        faults:
          type: array
          items:
            type: string
          description: Faults reported for the formation or its robots during the run.
        finished_ms:
          type:
          - integer
          - 'null'
          format: int64
          description: End, ms since the Unix epoch.
          minimum: 0
        formation_id:
          type: integer
          format: int64
          description: The formation that drove it.
          minimum: 0
        id:
          type: integer
          format: int64
          description: Run id.
          minimum: 0
        map:
          type:
          - string
          - 'null'
          description: |-
            The name of the map the run was driven on (the `paths` plot draws that map, kept with
            the run; `None` for runs recorded before maps were kept).
        min_pair_distance_m:
          type:
          - number
          - 'null'
          format: double
          description: Smallest distance between any two robots of the formation during the run, metres.
        plots:
          type: array
          items:
            type: string
          description: 'Plot names: `GET /api/v1/runs/{id}/plots/{name}.png`.'
        reason:
          type:
          - string
          - 'null'
          description: |-
            Why an aborted run ended, as its formation said: `aborted by request` for an
            operator's abort, `task 3 is blocked: …`, `task 3 failed: …` or `task 3 was cancelled`
            for the task runner's; `None` otherwise (and for runs recorded before it was kept).
        rms:
          type: array
          items:
            $ref: '#/components/schemas/RobotRms'
          description: RMS errors per robot.
        robots:
          type: array
          items:
            type: integer
            format: int32
            minimum: 0
          description: Robots, leader first.
        route_m:
          type: array
          items:
            type: array
            items:
              type: number
              format: double
          description: The route driven, metres (for the `paths` plot).
        safety:
          $ref: '#/components/schemas/SafetyCounters'
          description: Collision-guard trips and safety-filter interventions of the formation.
        samples:
          type: integer
          description: Rows recorded.
          minimum: 0
        started_ms:
          type: integer
          format: int64
          description: Start, ms since the Unix epoch.
          minimum: 0
        state:
          type: string
          description: '`recording`, `completed`, `aborted`, or `interrupted` (the server stopped mid-run).'
        task_id:
          oneOf:
          - $ref: '#/components/schemas/u64'
            description: The task it served, if any.
          - type: 'null'
    SafetyCounters:
      type: object
      description: How often the safety layers acted on a robot or a formation.
      required:
      - guard_trips
      - filter_interventions
      properties:
        filter_interventions:
          type: integer
          format: int64
          description: Control ticks in which the safety filter changed this robot's (or a member's) command.
          minimum: 0
        guard_trips:
          type: integer
          format: int64
          description: |-
            Times the collision guard stopped this robot (or a member of this formation) because
            two robots were closer than `1.25·D`. Counted once per trip, not per tick.
          minimum: 0
    ShippedMap:
      type: object
      description: A map shipped with the server (`GET /maps`).
      required:
      - file
      - map
      properties:
        file:
          type: string
          description: File name under the maps directory.
        map:
          $ref: '#/components/schemas/MapView'
          description: The map itself (PUT it to `/map` to use it).
    Snapshot:
      type: object
      description: 'Everything a client needs to draw the fleet: sent first on every WebSocket connection.'
      required:
      - map
      - routes
      - robots
      - formations
      - telemetry
      properties:
        formations:
          type: array
          items:
            $ref: '#/components/schemas/FormationView'
          description: Formations.
        map:
          $ref: '#/components/schemas/MapView'
          description: The map in use.
        robots:
          type: array
          items:
            $ref: '#/components/schemas/RobotView'
          description: Robots.
        routes:
          type: array
          items:
            $ref: '#/components/schemas/RouteView'
          description: Reserved routes.
        telemetry:
          $ref: '#/components/schemas/TelemetryFrame'
          description: The latest telemetry frame.
    TaskSpec:
      type: object
      description: A delivery task as submitted (`POST /api/v1/tasks`).
      required:
      - from
      - to
      - robots
      properties:
        from:
          $ref: '#/components/schemas/Place'
          description: 'Pickup place: the formation first drives here from where its leader stands.'
        offset_m:
          type: number
          format: double
          description: |-
            Spacing between consecutive robots along the route, metres (default 0.25; the
            magnitude of the thesis's Δ_x offsets of (4.4)).
          maximum: 2
          minimum: 0.15
        priority:
          type: integer
          format: int32
          description: Larger starts first among queued tasks (default 0); ties go by submission order.
        return_trip:
          type: boolean
          description: Drive back to the pickup along the same reserved route after the drop-off.
        robots:
          $ref: '#/components/schemas/RobotChoice'
          description: The robots that form the formation.
        to:
          $ref: '#/components/schemas/Place'
          description: Drop-off place.
        topology:
          $ref: '#/components/schemas/Topology'
          description: Link topology of the formation (default unidirectional).
      additionalProperties: false
    TaskState:
      type: string
      description: Where a task is in its life cycle.
      enum:
      - queued
      - planning
      - running
      - paused
      - blocked
      - completed
      - failed
      - aborted
    TaskTimes:
      type: object
      description: When things happened to a task, in milliseconds since the Unix epoch.
      required:
      - submitted_ms
      - updated_ms
      properties:
        finished_ms:
          type:
          - integer
          - 'null'
          format: int64
          description: Entered a terminal state.
          minimum: 0
        started_ms:
          type:
          - integer
          - 'null'
          format: int64
          description: First entered `running`.
          minimum: 0
        submitted_ms:
          type: integer
          format: int64
          description: Accepted.
          minimum: 0
        updated_ms:
          type: integer
          format: int64
          description: Last change of any kind.
          minimum: 0
    TaskView:
      type: object
      description: A task as the API returns it (`GET /api/v1/tasks/{id}`).
      required:
      - id
      - spec
      - state
      - progress
      - robots
      - route_ids
      - times
      properties:
        failure:
          type:
          - string
          - 'null'
          description: Why it failed (state `failed`).
        formation_id:
          type:
          - integer
          - 'null'
          format: int64
          description: The formation driving the current leg, if any.
          minimum: 0
        id:
          $ref: '#/components/schemas/u64'
          description: Task id.
        idempotency_key:
          type:
          - string
          - 'null'
          description: The `Idempotency-Key` it was submitted with, if any.
        pause_cause:
          oneOf:
          - $ref: '#/components/schemas/PauseCause'
            description: Why it is paused (state `paused`).
          - type: 'null'
        progress:
          $ref: '#/components/schemas/Progress'
          description: Current phase, route points reached, overall fraction.
        robots:
          type: array
          items:
            type: integer
            format: int32
            minimum: 0
          description: Assigned robots, leader first (empty until planned).
        route_ids:
          type: array
          items:
            type: integer
            format: int64
            minimum: 0
          description: Reserved routes of the task (empty until planned; released at the end).
        spec:
          $ref: '#/components/schemas/TaskSpec'
          description: What was asked.
        state:
          $ref: '#/components/schemas/TaskState'
          description: '`queued`, `planning`, `running`, `paused`, `completed`, `failed` or `aborted`.'
        times:
          $ref: '#/components/schemas/TaskTimes'
          description: Timestamps, ms since the Unix epoch.
        wait_message:
          type:
          - string
          - 'null'
          description: Why it waits, as a sentence ("robots 2, 3 busy").
        wait_reason:
          oneOf:
          - $ref: '#/components/schemas/WaitReason'
            description: Why it waits (state `queued`), structured.
          - type: 'null'
    TelemetryFrame:
      type: object
      description: The periodic telemetry message.
      required:
      - tick
      - t_s
      - estop
      - robots
      - formations
      properties:
        estop:
          type: boolean
          description: Whether the emergency stop is engaged.
        formations:
          type: array
          items:
            $ref: '#/components/schemas/FormationProgress'
          description: Every formation not yet removed.
        robots:
          type: array
          items:
            $ref: '#/components/schemas/RobotTelemetry'
          description: Every robot of the fleet.
        t_s:
          type: number
          format: double
          description: Seconds since the server started.
        tick:
          type: integer
          format: int64
          description: Control tick that produced the frame.
          minimum: 0
    TimingView:
      type: object
      description: |-
        Count, median, 99th percentile and maximum of one timing window, milliseconds (`None`
        before the first sample).
      required:
      - count
      properties:
        count:
          type: integer
          description: Samples in the window.
          minimum: 0
        max_ms:
          type:
          - number
          - 'null'
          format: double
          description: Maximum, ms.
        p50_ms:
          type:
          - number
          - 'null'
          format: double
          description: Median, ms.
        p99_ms:
          type:
          - number
          - 'null'
          format: double
          description: 99th percentile (nearest rank), ms.
    Tolerances:
      type: object
      description: Waypoint tolerances (the thesis's cota_xy and cota_θ).
      required:
      - xy_m
      - theta_m
      properties:
        theta_m:
          type: number
          format: double
          description: |-
            Radius inside which the reference heading is held at its last value, metres
            (thesis 0.10).
          exclusiveMinimum: 0
        xy_m:
          type: number
          format: double
          description: Radius inside which a route point counts as reached, metres (thesis 0.10).
          exclusiveMinimum: 0
      additionalProperties: false
    Topology:
      type: string
      description: How the formation's robots are linked (the thesis's CU and CB, §4.3).
      enum:
      - unidirectional
      - bidirectional
    WaitReason:
      oneOf:
      - type: object
        description: Named robots are in other formations.
        required:
        - robots
        - kind
        properties:
          kind:
            type: string
            enum:
            - robots_busy
          robots:
            type: array
            items:
              type: integer
              format: int32
              minimum: 0
            description: The busy robots.
      - type: object
        description: Named robots are offline or unknown to the fleet.
        required:
        - robots
        - kind
        properties:
          kind:
            type: string
            enum:
            - robots_offline
          robots:
            type: array
            items:
              type: integer
              format: int32
              minimum: 0
            description: The offline robots.
      - type: object
        description: Named robots are free but held for a task ahead in the queue.
        required:
        - robots
        - task
        - kind
        properties:
          kind:
            type: string
            enum:
            - robots_held
          robots:
            type: array
            items:
              type: integer
              format: int32
              minimum: 0
            description: The held robots.
          task:
            $ref: '#/components/schemas/u64'
            description: The task holding them.
      - type: object
        description: Fewer free robots than the count asks for.
        required:
        - needed
        - free
        - kind
        properties:
          free:
            type: integer
            description: Free robots not held for tasks ahead.
            minimum: 0
          kind:
            type: string
            enum:
            - not_enough_free_robots
          needed:
            type: integer
            description: Robots asked for.
            minimum: 0
      - type: object
        description: |-
          Enough robots are free, but no set of them can do the task with the other robots
          where they stand: a robot stands boxed in between them, or the others have no room
          off their way ([`crate::task::clearance::way_clearable`]).
        required:
        - needed
        - kind
        properties:
          kind:
            type: string
            enum:
            - no_clear_way
          needed:
            type: integer
            description: Robots asked for.
            minimum: 0
      - type: object
        description: The pickup or drop-off lies in a reserved route.
        required:
        - route
        - cells
        - kind
        properties:
          cells:
            type: array
            items:
              type: array
              items:
                type: integer
                format: int32
                minimum: 0
            description: The task's cells in that route, `[column, row]`.
          kind:
            type: string
            enum:
            - cells_reserved
          route:
            type: integer
            format: int64
            description: The route reserving them.
            minimum: 0
      - type: object
        description: The pickup or drop-off is also that of a task starting in the same pass.
        required:
        - task
        - cells
        - kind
        properties:
          cells:
            type: array
            items:
              type: array
              items:
                type: integer
                format: int32
                minimum: 0
            description: The shared cells, `[column, row]`.
          kind:
            type: string
            enum:
            - cells_claimed
          task:
            $ref: '#/components/schemas/u64'
            description: The starting task.
      - type: object
        description: |-
          The pickup or drop-off is also that of a task ahead in the queue, which waits: the
          cell is kept for it (first come, first served).
        required:
        - task
        - cells
        - kind
        properties:
          cells:
            type: array
            items:
              type: array
              items:
                type: integer
                format: int32
                minimum: 0
            description: The shared cells, `[column, row]`.
          kind:
            type: string
            enum:
            - cells_held
          task:
            $ref: '#/components/schemas/u64'
            description: The task ahead.
      - type: object
        description: |-
          The task could only reach its stops through the way a started task has still to
          drive, in a corridor where robots cannot pass ([`crate::task::ways`]).
        required:
        - task
        - kind
        properties:
          kind:
            type: string
            enum:
            - way_crossed
          task:
            $ref: '#/components/schemas/u64'
            description: The started task.
      - type: object
        description: Planning found no route that avoids the reserved cells (set by the runtime).
        required:
        - kind
        properties:
          kind:
            type: string
            enum:
            - no_free_route
      - type: object
        description: |-
          Robots or reservations hold the task: a started one makes no progress (state
          `blocked`), a queued one waits while robots in its way move aside.
        required:
        - reason
        - kind
        properties:
          kind:
            type: string
            enum:
            - blocked
          reason:
            type: string
            description: The cause in the operator's words (`robot 1 at (0,3) stands on the route`).
      description: Why a queued task does not start yet. Shown to clients (`Display` gives the sentence).
    WheelsView:
      type: object
      description: Left and right wheel speeds, rad/s.
      required:
      - left
      - right
      properties:
        left:
          type: number
          format: double
          description: Left wheel ω_l, rad/s.
        right:
          type: number
          format: double
          description: Right wheel ω_r, rad/s.
    WsMessage:
      oneOf:
      - allOf:
        - $ref: '#/components/schemas/Snapshot'
          description: |-
            The full state: the first message of every connection, and again whenever a new map
            is put in use (its routes were released with the old map).
        - type: object
          required:
          - type
          properties:
            type:
              type: string
              enum:
              - snapshot
        description: |-
          The full state: the first message of every connection, and again whenever a new map
          is put in use (its routes were released with the old map).
      - allOf:
        - $ref: '#/components/schemas/TelemetryFrame'
          description: Periodic telemetry (default 10 Hz).
        - type: object
          required:
          - type
          properties:
            type:
              type: string
              enum:
              - telemetry
        description: Periodic telemetry (default 10 Hz).
      - allOf:
        - $ref: '#/components/schemas/Event'
          description: A discrete event (started, waypoint reached, completed, fault …).
        - type: object
          required:
          - type
          properties:
            type:
              type: string
              enum:
              - event
        description: A discrete event (started, waypoint reached, completed, fault …).
      - type: object
        description: 'The client was too slow: `skipped` messages of `stream` were not sent to it.'
        required:
        - stream
        - skipped
        - type
        properties:
          skipped:
            type: integer
            format: int64
            description: How many messages were skipped.
            minimum: 0
          stream:
            $ref: '#/components/schemas/LaggedStream'
            description: Which stream skipped.
          type:
            type: string
            enum:
            - lagged
      description: Every message the server sends on the telemetry WebSocket, tagged by `type`.
    u64:
      type: integer
      format: int64
      minimum: 0
tags:
- name: system
  description: Health and emergency stop
- name: map
  description: The warehouse map
- name: routes
  description: Reserved routes (A* with reservations, trimmed corners)
- name: robots
  description: Robot state
- name: formations
  description: Formations driving reserved routes
- name: telemetry
  description: WebSocket telemetry and the event log
- name: sim
  description: Fault injection (simulated mode only)
- name: camera
  description: 'WebSocket camera view: overlaid JPEG frames'
- name: tasks
  description: 'Delivery tasks: queue, formation, reserved routes, return trip'
- name: runs
  description: 'Recorded formation runs: summaries, CSV signals, PNG plots'
