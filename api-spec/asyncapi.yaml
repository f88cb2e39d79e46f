asyncapi: 3.0.0
channels:
  telemetry:
    address: /api/v1/telemetry
    messages:
      event:
        $ref: '#/components/messages/event'
      lagged:
        $ref: '#/components/messages/lagged'
      snapshot:
        $ref: '#/components/messages/snapshot'
      telemetry:
        $ref: '#/components/messages/telemetry'
components:
  messages:
    event:
      name: event
      payload:
        $ref: '#/components/schemas/WsMessage'
      summary: 'Discrete event: started, waypoint reached, completed, fault … (type = event)'
    lagged:
      name: lagged
      payload:
        $ref: '#/components/schemas/WsMessage'
      summary: Frames or events skipped for a slow client (type = lagged)
    snapshot:
      name: snapshot
      payload:
        $ref: '#/components/schemas/WsMessage'
      summary: Full state on connect (type = snapshot)
    telemetry:
      name: telemetry
      payload:
        $ref: '#/components/schemas/WsMessage'
      summary: Periodic per-robot pose, v, ω, errors, wheel speeds, pose age and formation progress (type = telemetry)
  schemas:
    ConnectivityParam:
      description: Search neighbourhood for route planning.
      enum:
      - four
      - eight
      type: string
    Coupling:
      additionalProperties: false
      description: Consensus coupling gains (thesis 4.4); both must be > 0.
      properties:
        c_x:
          description: C_x.
          exclusiveMinimum: 0
          format: double
          type: number
        c_y:
          description: C_y.
          exclusiveMinimum: 0
          format: double
          type: number
      required:
      - c_x
      - c_y
      type: object
    Direction:
      description: Which way a formation drives its route.
      enum:
      - forward
      - reverse
      type: string
    ErrorBody:
      description: The body of every error response.
      properties:
        error:
          description: Machine-readable code, e.g. `not_found`, `no_path`, `route_in_use`, `invalid_json`.
          type: string
        message:
          description: Human-readable explanation.
          type: string
      required:
      - error
      - message
      type: object
    ErrorView:
      description: 'The robot-frame tracking errors of the thesis (3.14): `e_x`, `e_y`, `e_θ`.'
      properties:
        theta:
          description: Heading error e_θ, radians.
          format: double
          type: number
        x:
          description: Longitudinal error e_x, metres.
          format: double
          type: number
        y:
          description: Lateral error e_y, metres.
          format: double
          type: number
      required:
      - x
      - y
      - theta
      type: object
    EstopStatus:
      description: The e-stop as read after a command (`POST /estop`, `POST /estop/clear`).
      properties:
        engaged:
          description: Whether the emergency stop is engaged.
          type: boolean
        paused_formations:
          description: |-
            Formations the e-stop paused that are still paused, by id. Clearing the e-stop starts
            nothing: they wait for `POST /api/v1/resume-all` (or a resume each).
          items:
            format: int64
            minimum: 0
            type: integer
          type: array
      required:
      - engaged
      - paused_formations
      type: object
    Event:
      description: A discrete event with its order number and time.
      properties:
        event:
          $ref: '#/components/schemas/EventKind'
          description: What happened.
        seq:
          description: Event sequence number, increasing from 1.
          format: int64
          minimum: 0
          type: integer
        t_s:
          description: Seconds since the server started.
          format: double
          type: number
      required:
      - seq
      - t_s
      - event
      type: object
    EventKind:
      description: What happened, in a discrete event.
      oneOf:
      - description: A formation started driving.
        properties:
          formation_id:
            description: Formation id.
            format: int64
            minimum: 0
            type: integer
          kind:
            enum:
            - started
            type: string
        required:
        - formation_id
        - kind
        type: object
      - description: A formation was paused.
        properties:
          formation_id:
            description: Formation id.
            format: int64
            minimum: 0
            type: integer
          kind:
            enum:
            - paused
            type: string
        required:
        - formation_id
        - kind
        type: object
      - description: A paused formation resumed.
        properties:
          formation_id:
            description: Formation id.
            format: int64
            minimum: 0
            type: integer
          kind:
            enum:
            - resumed
            type: string
        required:
        - formation_id
        - kind
        type: object
      - description: The leader reached a route point.
        properties:
          count:
            description: Number of route points.
            minimum: 0
            type: integer
          formation_id:
            description: Formation id.
            format: int64
            minimum: 0
            type: integer
          index:
            description: Index of the point reached.
            minimum: 0
            type: integer
          kind:
            enum:
            - waypoint_reached
            type: string
        required:
        - formation_id
        - index
        - count
        - kind
        type: object
      - description: The formation reached the end of its route.
        properties:
          duration_s:
            description: Seconds from start to completion (pauses included).
            format: double
            type: number
          formation_id:
            description: Formation id.
            format: int64
            minimum: 0
            type: integer
          kind:
            enum:
            - completed
            type: string
        required:
        - formation_id
        - duration_s
        - kind
        type: object
      - description: A formation was aborted.
        properties:
          formation_id:
            description: Formation id.
            format: int64
            minimum: 0
            type: integer
          kind:
            enum:
            - aborted
            type: string
          reason:
            description: Why.
            type: string
        required:
        - formation_id
        - reason
        - kind
        type: object
      - description: Something went wrong with a robot or a formation.
        properties:
          code:
            $ref: '#/components/schemas/FaultCode'
            description: Machine-readable code.
          formation_id:
            description: The formation concerned, if any.
            format: int64
            minimum: 0
            type:
            - integer
            - 'null'
          kind:
            enum:
            - fault
            type: string
          message:
            description: Human-readable explanation.
            type: string
          robot_id:
            description: The robot concerned, if any.
            format: int32
            minimum: 0
            type:
            - integer
            - 'null'
        required:
        - code
        - message
        - kind
        type: object
      - description: A fault condition ended (pose fresh again, link back online).
        properties:
          code:
            $ref: '#/components/schemas/FaultCode'
            description: Machine-readable code of the fault that ended.
          kind:
            enum:
            - recovered
            type: string
          robot_id:
            description: The robot concerned.
            format: int32
            minimum: 0
            type: integer
        required:
        - code
        - robot_id
        - kind
        type: object
      - description: A task changed state (queued, planning, running, paused, completed, failed, aborted).
        properties:
          kind:
            enum:
            - task_changed
            type: string
          message:
            description: Why (wait, pause or failure reason), when there is one.
            type:
            - string
            - 'null'
          state:
            $ref: '#/components/schemas/TaskState'
            description: Its new state.
          task_id:
            description: Task id.
            format: int64
            minimum: 0
            type: integer
        required:
        - task_id
        - state
        - kind
        type: object
      - description: 'The emergency stop was engaged: every robot commanded to zero.'
        properties:
          kind:
            enum:
            - estop_engaged
            type: string
        required:
        - kind
        type: object
      - description: The emergency stop was cleared.
        properties:
          kind:
            enum:
            - estop_cleared
            type: string
        required:
        - kind
        type: object
    FaultAck:
      description: The answer to an injected fault.
      properties:
        duration_s:
          description: Seconds until the fault ends by itself, if timed.
          format: double
          type:
          - number
          - 'null'
        kind:
          description: The fault kind applied, e.g. `hide_marker`.
          type: string
        robot_id:
          description: The robot concerned, if any.
          format: int32
          minimum: 0
          type:
          - integer
          - 'null'
      required:
      - kind
      type: object
    FaultCode:
      description: What kind of fault a [`EventKind::Fault`] reports (and a [`EventKind::Recovered`] ends).
      enum:
      - pose_stale
      - link_offline
      - collision_guard
      - formation_blocked
      type: string
    FaultRequest:
      description: A fault to inject, tagged by `kind`.
      oneOf:
      - additionalProperties: false
        description: Hide a robot's marker from the camera for `duration_s` seconds.
        properties:
          duration_s:
            description: Seconds, (0, 600].
            exclusiveMinimum: 0
            format: double
            maximum: 600
            type: number
          kind:
            enum:
            - hide_marker
            type: string
          robot_id:
            description: Robot id.
            format: int32
            minimum: 0
            type: integer
        required:
        - robot_id
        - duration_s
        - kind
        type: object
      - additionalProperties: false
        description: Black out a rectangle of the camera image for `duration_s` seconds.
        properties:
          duration_s:
            description: Seconds, (0, 600].
            exclusiveMinimum: 0
            format: double
            maximum: 600
            type: number
          height:
            description: Height, pixels (> 0).
            format: int32
            maximum: 8192
            minimum: 1
            type: integer
          kind:
            enum:
            - occlude
            type: string
          width:
            description: Width, pixels (> 0).
            format: int32
            maximum: 8192
            minimum: 1
            type: integer
          x:
            description: Left column, pixels.
            format: int32
            maximum: 8192
            minimum: -8192
            type: integer
          y:
            description: Top row, pixels.
            format: int32
            maximum: 8192
            minimum: -8192
            type: integer
        required:
        - x
        - y
        - width
        - height
        - duration_s
        - kind
        type: object
      - additionalProperties: false
        description: Freeze the camera (the same old image, every pose ages) for `duration_s` seconds.
        properties:
          duration_s:
            description: Seconds, (0, 600].
            exclusiveMinimum: 0
            format: double
            maximum: 600
            type: number
          kind:
            enum:
            - freeze_camera
            type: string
        required:
        - duration_s
        - kind
        type: object
      - additionalProperties: false
        description: Cut a robot's serial link (the port vanishes); restored after `duration_s` if given.
        properties:
          duration_s:
            description: Seconds until the port returns by itself, (0, 600]; absent = until `restore_link`.
            exclusiveMinimum: 0
            format: double
            maximum: 600
            type:
            - number
            - 'null'
          kind:
            enum:
            - cut_link
            type: string
          robot_id:
            description: Robot id.
            format: int32
            minimum: 0
            type: integer
        required:
        - robot_id
        - kind
        type: object
      - additionalProperties: false
        description: Restore a cut serial link (the port returns).
        properties:
          kind:
            enum:
            - restore_link
            type: string
          robot_id:
            description: Robot id.
            format: int32
            minimum: 0
            type: integer
        required:
        - robot_id
        - kind
        type: object
      - additionalProperties: false
        description: Gaussian noise on a robot's marker pose as the camera sees it, for `duration_s`.
        properties:
          duration_s:
            description: Seconds, (0, 600].
            exclusiveMinimum: 0
            format: double
            maximum: 600
            type: number
          kind:
            enum:
            - pose_noise
            type: string
          robot_id:
            description: Robot id.
            format: int32
            minimum: 0
            type: integer
          sigma_m:
            description: Standard deviation of x and y, metres, [0, 0.5].
            format: double
            maximum: 0.5
            minimum: 0
            type: number
          sigma_rad:
            description: Standard deviation of the heading, radians, [0, 1]; default 0.
            format: double
            maximum: 1
            minimum: 0
            type: number
        required:
        - robot_id
        - sigma_m
        - duration_s
        - kind
        type: object
      - additionalProperties: false
        description: Push a robot by `(dx, dy)` metres in the simulated world (|dx|, |dy| ≤ 1).
        properties:
          dx:
            description: Shift along x, metres.
            format: double
            maximum: 1
            minimum: -1
            type: number
          dy:
            description: Shift along y, metres.
            format: double
            maximum: 1
            minimum: -1
            type: number
          kind:
            enum:
            - push
            type: string
          robot_id:
            description: Robot id.
            format: int32
            minimum: 0
            type: integer
        required:
        - robot_id
        - dx
        - dy
        - kind
        type: object
      - description: End every camera fault now (links stay as they are).
        properties:
          kind:
            enum:
            - clear
            type: string
        required:
        - kind
        type: object
    FormationProgress:
      description: Progress of a formation in a telemetry frame.
      properties:
        elapsed_s:
          description: Seconds spent running so far.
          format: double
          type: number
        id:
          description: Formation id.
          format: int64
          minimum: 0
          type: integer
        progress:
          description: Fraction of route points reached, 0..1.
          format: double
          type: number
        state:
          $ref: '#/components/schemas/FormationState'
          description: Life-cycle state.
        waypoint_count:
          description: Number of route points.
          minimum: 0
          type: integer
        waypoint_index:
          description: Index of the route point the leader is regulating to.
          minimum: 0
          type: integer
      required:
      - id
      - state
      - waypoint_index
      - waypoint_count
      - progress
      - elapsed_s
      type: object
    FormationRequest:
      additionalProperties: false
      description: '`POST /formations`.'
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
          description: 'Explicit links `[from_robot, to_robot]`: `to` listens to `from`.'
          items:
            items:
              format: int32
              minimum: 0
              type: integer
            maxItems: 2
            minItems: 2
            type: array
          type:
          - array
          - 'null'
        members:
          description: Members, leader first.
          items:
            $ref: '#/components/schemas/MemberRequest'
          minItems: 1
          type: array
        route_id:
          description: The reserved route to drive.
          format: int64
          minimum: 0
          type: integer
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
      required:
      - route_id
      - members
      type: object
    FormationState:
      description: Life cycle of a formation.
      enum:
      - created
      - running
      - paused
      - completed
      - aborted
      type: string
    FormationView:
      description: A formation.
      properties:
        blocked:
          description: |-
            Why it makes no progress: the progress watchdog fired (its members gained no distance
            along the route for the stall timeout), or the collision guard paused it.
          type:
          - string
          - 'null'
        coupling:
          $ref: '#/components/schemas/Coupling'
          description: Coupling gains.
        direction:
          $ref: '#/components/schemas/Direction'
          description: Direction along the route.
        elapsed_s:
          description: Seconds spent since start (0 before).
          format: double
          type: number
        id:
          description: Formation id.
          format: int64
          minimum: 0
          type: integer
        links:
          description: Links `[from_robot, to_robot]`.
          items:
            items:
              format: int32
              minimum: 0
              type: integer
            type: array
          type: array
        members:
          description: Members, leader first.
          items:
            $ref: '#/components/schemas/MemberView'
          type: array
        paused_for:
          description: |-
            Why the fleet paused it by itself, while it stays paused: a member unseen by the
            camera or with its link offline (`control.resume_when_seen = false`).
          type:
          - string
          - 'null'
        progress:
          description: Fraction of route points reached, 0..1.
          format: double
          type: number
        reason:
          description: Why the formation ended, when aborted.
          type:
          - string
          - 'null'
        route_id:
          description: The route it drives.
          format: int64
          minimum: 0
          type: integer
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
          description: Number of route points.
          minimum: 0
          type: integer
        waypoint_index:
          description: Route point the leader regulates to.
          minimum: 0
          type: integer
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
      type: object
    Gains:
      additionalProperties: false
      description: Regulation gains of one robot (thesis 3.11/3.12, 4.2/4.3); all must be > 0.
      properties:
        k_theta:
          description: k_θ.
          exclusiveMinimum: 0
          format: double
          type: number
        k_x:
          description: k_x.
          exclusiveMinimum: 0
          format: double
          type: number
        k_y:
          description: k_y.
          exclusiveMinimum: 0
          format: double
          type: number
      required:
      - k_x
      - k_y
      - k_theta
      type: object
    Health:
      description: '`GET /health`.'
      properties:
        estop:
          description: Whether the emergency stop is engaged.
          type: boolean
        simulated:
          description: Whether the embedded simulator drives the robots.
          type: boolean
        status:
          description: Always `ok` when the server answers.
          type: string
        ticks:
          description: Control ticks run.
          format: int64
          minimum: 0
          type: integer
        uptime_s:
          description: Seconds since start.
          format: double
          type: number
        version:
          description: Crate version.
          type: string
      required:
      - status
      - version
      - simulated
      - uptime_s
      - ticks
      - estop
      type: object
    HeuristicParam:
      description: A* heuristic.
      enum:
      - manhattan
      - euclidean
      - octile
      type: string
    LaggedStream:
      description: Which stream a `lagged` message is about.
      enum:
      - telemetry
      - events
      type: string
    LinkStateView:
      description: State of a robot's serial link.
      enum:
      - online
      - offline
      type: string
    LoggedEvent:
      description: One entry of the event log.
      properties:
        at_ms:
          description: When it was logged, ms since the Unix epoch.
          format: int64
          minimum: 0
          type: integer
        event:
          $ref: '#/components/schemas/EventKind'
          description: What happened.
        id:
          description: |-
            Position in the log: increasing, never reused, kept across restarts. Pass the last one
            read as `since` to read what came after it.
          format: int64
          minimum: 0
          type: integer
        seq:
          description: |-
            The event's sequence number in the server run that emitted it (`seq` on the
            WebSocket; starts again from 1 after a restart).
          format: int64
          minimum: 0
          type: integer
        t_s:
          description: Seconds since that server run started (`t_s` on the WebSocket).
          format: double
          type: number
        task_id:
          description: 'The task concerned: named by the event, or the task of the event''s formation.'
          format: int64
          minimum: 0
          type:
          - integer
          - 'null'
      required:
      - id
      - at_ms
      - seq
      - t_s
      - event
      type: object
    MapView:
      additionalProperties: false
      description: 'A map as JSON: MovingAI-style rows (`.` free, `@` blocked) plus its metric placement.'
      properties:
        cell_size_m:
          description: Side of one cell, metres.
          exclusiveMinimum: 0
          format: double
          type: number
        height:
          description: Height in cells (rows).
          format: int32
          maximum: 1024
          minimum: 1
          type: integer
        name:
          description: Map name.
          type: string
        origin_m:
          description: World position of the map's lower-left corner, metres `[x, y]`.
          items:
            format: double
            type: number
          maxItems: 2
          minItems: 2
          type: array
        parking:
          description: |-
            Names of the stations that are parking places: robots whose task is over wait there,
            off the corridors.
          items:
            type: string
          type: array
        rows:
          description: One string per row, top row first; `.` free, `@` (or `T`, `O`, `W`) blocked.
          items:
            type: string
          maxItems: 1024
          minItems: 1
          type: array
        stations:
          additionalProperties:
            items:
              format: int32
              minimum: 0
              type: integer
            type: array
          description: 'Named stations: name → `[column, row]`.'
          propertyNames:
            type: string
          type: object
        width:
          description: Width in cells (columns).
          format: int32
          maximum: 1024
          minimum: 1
          type: integer
      required:
      - name
      - width
      - height
      - cell_size_m
      - rows
      type: object
    MemberRequest:
      additionalProperties: false
      description: One member of a formation request.
      properties:
        gains:
          oneOf:
          - $ref: '#/components/schemas/Gains'
            description: 'Gains; default: the thesis''s experiment-1 gains.'
          - type: 'null'
        offset_m:
          description: Longitudinal offset Δ relative to the route, metres (> 0 ahead, < 0 behind).
          format: double
          type: number
        robot_id:
          description: Robot id.
          format: int32
          minimum: 0
          type: integer
      required:
      - robot_id
      type: object
    MemberView:
      description: One member of a formation, as stored.
      properties:
        error:
          $ref: '#/components/schemas/ErrorView'
          description: Latest tracking errors (3.14).
        gains:
          $ref: '#/components/schemas/Gains'
          description: Gains in use.
        offset_m:
          description: Longitudinal offset Δ, metres.
          format: double
          type: number
        robot_id:
          description: Robot id.
          format: int32
          minimum: 0
          type: integer
      required:
      - robot_id
      - offset_m
      - gains
      - error
      type: object
    MetricsView:
      description: '`GET /metrics`: the control loop''s and the camera''s timing over their newest samples.'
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
      required:
      - tick_period
      - pose_age_at_use
      - tick_to_write
      - detect
      type: object
    PauseCause:
      description: Why a running task was paused.
      enum:
      - operator
      - estop
      - restart
      - member_lost
      type: string
    Phase:
      description: One leg of a task's trip.
      enum:
      - to_pickup
      - to_dropoff
      - return
      type: string
    Place:
      description: |-
        A place on the map: a cell `[column, row]` or the name of a station of the map in use.

        JSON: `[12, 3]` or `"dock-a"`.
      oneOf:
      - description: 'A cell given as `[column, row]` (MovingAI order: row 0 at the top).'
        items:
          format: int32
          minimum: 0
          type: integer
        maxItems: 2
        minItems: 2
        type: array
      - description: A station name from the map's metadata sidecar.
        type: string
    PoseView:
      description: A planar pose in the world frame (metres, radians), as sent to clients.
      properties:
        theta:
          description: Heading, radians in (-π, π], counter-clockwise from +x.
          format: double
          type: number
        x:
          description: Metres along the world x axis.
          format: double
          type: number
        y:
          description: Metres along the world y axis.
          format: double
          type: number
      required:
      - x
      - y
      - theta
      type: object
    Progress:
      description: |-
        How far a task is: which phase, and how many of the phase's route points were reached.

        `current` always indexes a phase: once every phase is done it stays on the last one,
        with `done` set. `fraction` weights every phase equally (a phase counts `reached / total`
        of its share); it is a display figure, not a distance.
      properties:
        current:
          description: The phase being driven (the last one once `done`).
          minimum: 0
          type: integer
        done:
          description: Whether every phase is done.
          type: boolean
        fraction:
          format: double
          type: number
        phases:
          items:
            $ref: '#/components/schemas/Phase'
          type: array
        reached:
          minimum: 0
          type: integer
        total:
          minimum: 0
          type: integer
      required:
      - phases
      - current
      - reached
      - total
      - fraction
      type: object
    Pruned:
      description: What `DELETE /tasks` deleted.
      properties:
        pruned:
          description: The ids of the deleted tasks (their runs and logged events are kept).
          items:
            $ref: '#/components/schemas/u64'
          type: array
      required:
      - pruned
      type: object
    ResumeAll:
      description: What `POST /api/v1/resume-all` resumed.
      properties:
        formations:
          description: The formations resumed (state `running`), by id.
          items:
            $ref: '#/components/schemas/FormationView'
          type: array
        tasks:
          description: The tasks on them, resumed with them.
          items:
            $ref: '#/components/schemas/TaskView'
          type: array
      required:
      - formations
      - tasks
      type: object
    RobotChoice:
      description: |-
        Which robots do the task: named robots, or a number of free robots the server chooses
        (the free robots nearest the pickup, see [`crate::task::select_nearest`]).

        JSON: `[1, 2]` (ids) or `2` (count).
      oneOf:
      - description: 'These robots (order not significant: the server orders them along the route).'
        items:
          format: int32
          minimum: 0
          type: integer
        minItems: 1
        type: array
        uniqueItems: true
      - description: This many free robots, chosen by the server.
        minimum: 1
        type: integer
    RobotRms:
      description: RMS tracking errors of one robot over a run.
      properties:
        e_theta:
          description: RMS of e_θ, radians.
          format: double
          type: number
        e_x:
          description: RMS of e_x, metres.
          format: double
          type: number
        e_y:
          description: RMS of e_y, metres.
          format: double
          type: number
        robot_id:
          description: Robot id.
          format: int32
          minimum: 0
          type: integer
      required:
      - robot_id
      - e_x
      - e_y
      - e_theta
      type: object
    RobotStatus:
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
      type: string
    RobotTelemetry:
      description: One robot in a telemetry frame.
      properties:
        error:
          $ref: '#/components/schemas/ErrorView'
          description: Tracking errors (3.14) of the robot's controller.
        formation_id:
          description: The formation the robot belongs to, if any.
          format: int64
          minimum: 0
          type:
          - integer
          - 'null'
        id:
          description: Robot id.
          format: int32
          minimum: 0
          type: integer
        link:
          $ref: '#/components/schemas/LinkStateView'
          description: Serial link state.
        marker_id:
          description: ArUco marker id.
          format: int32
          minimum: 0
          type: integer
        omega:
          description: Commanded angular speed ω, rad/s (after saturation).
          format: double
          type: number
        pose:
          oneOf:
          - $ref: '#/components/schemas/PoseView'
            description: Last observed pose, if the robot was ever seen.
          - type: 'null'
        pose_age_ms:
          description: Age of that pose when this frame was made, milliseconds.
          format: double
          type:
          - number
          - 'null'
        saturated:
          description: Whether a wheel speed was clamped to the saturation limit this tick.
          type: boolean
        status:
          $ref: '#/components/schemas/RobotStatus'
          description: What the robot is doing, or what keeps it from doing it.
        status_reason:
          description: |-
            Why it has that status, in the operator's words ("pose 5.0 s old", "link offline",
            "moving out of the way of task 7"); absent for `idle`.
          type:
          - string
          - 'null'
        v:
          description: Commanded linear speed v, m/s (after saturation).
          format: double
          type: number
        wheels:
          $ref: '#/components/schemas/WheelsView'
          description: Commanded wheel speeds, rad/s.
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
      type: object
    RobotView:
      description: A robot's state.
      properties:
        error:
          $ref: '#/components/schemas/ErrorView'
          description: Tracking errors (3.14).
        formation_id:
          description: Formation membership.
          format: int64
          minimum: 0
          type:
          - integer
          - 'null'
        id:
          description: Robot id.
          format: int32
          minimum: 0
          type: integer
        link:
          $ref: '#/components/schemas/LinkStateView'
          description: Serial link state.
        marker_id:
          description: ArUco marker id.
          format: int32
          minimum: 0
          type: integer
        max_wheel_speed_rad_s:
          description: Wheel speed limit, rad/s.
          format: double
          type: number
        omega:
          description: Commanded ω, rad/s.
          format: double
          type: number
        pose:
          oneOf:
          - $ref: '#/components/schemas/PoseView'
            description: Last observed pose.
          - type: 'null'
        pose_age_ms:
          description: Age of that pose, ms.
          format: double
          type:
          - number
          - 'null'
        safety:
          $ref: '#/components/schemas/SafetyCounters'
          description: Collision-guard trips and safety-filter interventions.
        serial:
          description: Serial port path, when known.
          type:
          - string
          - 'null'
        status:
          $ref: '#/components/schemas/RobotStatus'
          description: What the robot is doing, or what keeps it from doing it.
        status_reason:
          description: |-
            Why it has that status, in the operator's words ("pose 5.0 s old", "link offline",
            "moving out of the way of task 7"); absent for `idle`.
          type:
          - string
          - 'null'
        v:
          description: Commanded v, m/s.
          format: double
          type: number
        wheel_base_m:
          description: Wheel base L, m.
          format: double
          type: number
        wheel_radius_m:
          description: Wheel radius R, m.
          format: double
          type: number
        wheels:
          $ref: '#/components/schemas/WheelsView'
          description: Commanded wheel speeds, rad/s.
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
      type: object
    RoutePreview:
      description: A route as it would be planned now, not reserved (`POST /routes/preview`).
      properties:
        cells:
          description: The A* cells from start to goal (none of them reserved by the preview).
          items:
            items:
              format: int32
              minimum: 0
              type: integer
            type: array
          type: array
        cost:
          description: Path cost (cells moved; diagonals √2).
          format: double
          type: number
        goal:
          description: Goal cell.
          items:
            format: int32
            minimum: 0
            type: integer
          type: array
        start:
          description: Start cell.
          items:
            format: int32
            minimum: 0
            type: integer
          type: array
        waypoints_m:
          description: Corner-trimmed route points in metres `[x, y]` (thesis Algorithm 3).
          items:
            items:
              format: double
              type: number
            type: array
          type: array
      required:
      - start
      - goal
      - cells
      - waypoints_m
      - cost
      type: object
    RouteRequest:
      additionalProperties: false
      description: '`POST /routes`: plan and reserve a route (thesis Algorithm 2).'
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
      required:
      - start
      - goal
      type: object
    RouteView:
      description: A reserved route.
      properties:
        cells:
          description: The A* cells from start to goal, all reserved for this route.
          items:
            items:
              format: int32
              minimum: 0
              type: integer
            type: array
          type: array
        cost:
          description: Path cost (cells moved; diagonals √2).
          format: double
          type: number
        goal:
          description: Goal cell.
          items:
            format: int32
            minimum: 0
            type: integer
          type: array
        id:
          description: Route id.
          format: int64
          minimum: 0
          type: integer
        in_use_by:
          description: The formation currently driving (or about to drive) it, if any.
          format: int64
          minimum: 0
          type:
          - integer
          - 'null'
        start:
          description: Start cell.
          items:
            format: int32
            minimum: 0
            type: integer
          type: array
        waypoints_m:
          description: Corner-trimmed route points in metres `[x, y]` (thesis Algorithm 3).
          items:
            items:
              format: double
              type: number
            type: array
          type: array
      required:
      - id
      - start
      - goal
      - cells
      - waypoints_m
      - cost
      type: object
    RunSummary:
      description: A run's summary (`GET /api/v1/runs/{id}`).
      properties:
        dropped_samples:
          description: Samples lost because the recorder fell behind (the control loop never waits).
          format: int64
          minimum: 0
          type: integer
        duration_s:
          description: 'Completion time: seconds from the first to the last recorded sample.'
          format: double
          type: number
        faults:
          description: Faults reported for the formation or its robots during the run.
          items:
            type: string
          type: array
        finished_ms:
          description: End, ms since the Unix epoch.
          format: int64
          minimum: 0
          type:
          - integer
          - 'null'
        formation_id:
          description: The formation that drove it.
          format: int64
          minimum: 0
          type: integer
        id:
          description: Run id.
          format: int64
          minimum: 0
          type: integer
        map:
          description: |-
            The name of the map the run was driven on (the `paths` plot draws that map, kept with
            the run; `None` for runs recorded before maps were kept).
          type:
          - string
          - 'null'
        min_pair_distance_m:
          description: Smallest distance between any two robots of the formation during the run, metres.
          format: double
          type:
          - number
          - 'null'
        plots:
          description: 'Plot names: `GET /api/v1/runs/{id}/plots/{name}.png`.'
          items:
            type: string
          type: array
        reason:
          description: |-
            Why an aborted run ended, as its formation said: `aborted by request` for an
            operator's abort, `task 3 is blocked: …`, `task 3 failed: …` or `task 3 was cancelled`
            for the task runner's; `None` otherwise (and for runs recorded before it was kept).
          type:
          - string
          - 'null'
        rms:
          description: RMS errors per robot.
          items:
            $ref: '#/components/schemas/RobotRms'
          type: array
        robots:
          description: Robots, leader first.
          items:
            format: int32
            minimum: 0
            type: integer
          type: array
        route_m:
          description: The route driven, metres (for the `paths` plot).
          items:
            items:
              format: double
              type: number
            type: array
          type: array
        safety:
          $ref: '#/components/schemas/SafetyCounters'
          description: Collision-guard trips and safety-filter interventions of the formation.
        samples:
          description: Rows recorded.
          minimum: 0
          type: integer
        started_ms:
          description: Start, ms since the Unix epoch.
          format: int64
          minimum: 0
          type: integer
        state:
          description: '`recording`, `completed`, `aborted`, or `interrupted` (the server stopped mid-run).'
          type: string
        task_id:
          oneOf:
          - $ref: '#/components/schemas/u64'
            description: The task it served, if any.
          - type: 'null'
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
      type: object
    SafetyCounters:
      description: How often the safety layers acted on a robot or a formation.
      properties:
        filter_interventions:
          description: Control ticks in which the safety filter changed this robot's (or a member's) command.
          format: int64
          minimum: 0
          type: integer
        guard_trips:
          description: |-
            Times the collision guard stopped this robot (or a member of this formation) because
            two robots were closer than `1.25·D`. Counted once per trip, not per tick.
          format: int64
          minimum: 0
          type: integer
      required:
      - guard_trips
      - filter_interventions
      type: object
    ShippedMap:
      description: A map shipped with the server (`GET /maps`).
      properties:
        file:
          description: File name under the maps directory.
          type: string
        map:
          $ref: '#/components/schemas/MapView'
          description: The map itself (PUT it to `/map` to use it).
      required:
      - file
      - map
      type: object
    Snapshot:
      description: 'Everything a client needs to draw the fleet: sent first on every WebSocket connection.'
      properties:
        formations:
          description: Formations.
          items:
            $ref: '#/components/schemas/FormationView'
          type: array
        map:
          $ref: '#/components/schemas/MapView'
          description: The map in use.
        robots:
          description: Robots.
          items:
            $ref: '#/components/schemas/RobotView'
          type: array
        routes:
          description: Reserved routes.
          items:
            $ref: '#/components/schemas/RouteView'
          type: array
        telemetry:
          $ref: '#/components/schemas/TelemetryFrame'
          description: The latest telemetry frame.
      required:
      - map
      - routes
      - robots
      - formations
      - telemetry
      type: object
    TaskSpec:
      additionalProperties: false
      description: A delivery task as submitted (`POST /api/v1/tasks`).
      properties:
        from:
          $ref: '#/components/schemas/Place'
          description: 'Pickup place: the formation first drives here from where its leader stands.'
        offset_m:
          description: |-
            Spacing between consecutive robots along the route, metres (default 0.25; the
            magnitude of the thesis's Δ_x offsets of (4.4)).
          format: double
          maximum: 2
          minimum: 0.15
          type: number
        priority:
          description: Larger starts first among queued tasks (default 0); ties go by submission order.
          format: int32
          type: integer
        return_trip:
          description: Drive back to the pickup along the same reserved route after the drop-off.
          type: boolean
        robots:
          $ref: '#/components/schemas/RobotChoice'
          description: The robots that form the formation.
        to:
          $ref: '#/components/schemas/Place'
          description: Drop-off place.
        topology:
          $ref: '#/components/schemas/Topology'
          description: Link topology of the formation (default unidirectional).
      required:
      - from
      - to
      - robots
      type: object
    TaskState:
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
      type: string
    TaskTimes:
      description: When things happened to a task, in milliseconds since the Unix epoch.
      properties:
        finished_ms:
          description: Entered a terminal state.
          format: int64
          minimum: 0
          type:
          - integer
          - 'null'
        started_ms:
          description: First entered `running`.
          format: int64
          minimum: 0
          type:
          - integer
          - 'null'
        submitted_ms:
          description: Accepted.
          format: int64
          minimum: 0
          type: integer
        updated_ms:
          description: Last change of any kind.
          format: int64
          minimum: 0
          type: integer
      required:
      - submitted_ms
      - updated_ms
      type: object
    TaskView:
      description: A task as the API returns it (`GET /api/v1/tasks/{id}`).
      properties:
        failure:
          description: Why it failed (state `failed`).
          type:
          - string
          - 'null'
        formation_id:
          description: The formation driving the current leg, if any.
          format: int64
          minimum: 0
          type:
          - integer
          - 'null'
        id:
          $ref: '#/components/schemas/u64'
          description: Task id.
        idempotency_key:
          description: The `Idempotency-Key` it was submitted with, if any.
          type:
          - string
          - 'null'
        pause_cause:
          oneOf:
          - $ref: '#/components/schemas/PauseCause'
            description: Why it is paused (state `paused`).
          - type: 'null'
        progress:
          $ref: '#/components/schemas/Progress'
          description: Current phase, route points reached, overall fraction.
        robots:
          description: Assigned robots, leader first (empty until planned).
          items:
            format: int32
            minimum: 0
            type: integer
          type: array
        route_ids:
          description: Reserved routes of the task (empty until planned; released at the end).
          items:
            format: int64
            minimum: 0
            type: integer
          type: array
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
          description: Why it waits, as a sentence ("robots 2, 3 busy").
          type:
          - string
          - 'null'
        wait_reason:
          oneOf:
          - $ref: '#/components/schemas/WaitReason'
            description: Why it waits (state `queued`), structured.
          - type: 'null'
      required:
      - id
      - spec
      - state
      - progress
      - robots
      - route_ids
      - times
      type: object
    TelemetryFrame:
      description: The periodic telemetry message.
      properties:
        estop:
          description: Whether the emergency stop is engaged.
          type: boolean
        formations:
          description: Every formation not yet removed.
          items:
            $ref: '#/components/schemas/FormationProgress'
          type: array
        robots:
          description: Every robot of the fleet.
          items:
            $ref: '#/components/schemas/RobotTelemetry'
          type: array
        t_s:
          description: Seconds since the server started.
          format: double
          type: number
        tick:
          description: Control tick that produced the frame.
          format: int64
          minimum: 0
          type: integer
      required:
      - tick
      - t_s
      - estop
      - robots
      - formations
      type: object
    TimingView:
      description: |-
        Count, median, 99th percentile and maximum of one timing window, milliseconds (`None`
        before the first sample).
      properties:
        count:
          description: Samples in the window.
          minimum: 0
          type: integer
        max_ms:
          description: Maximum, ms.
          format: double
          type:
          - number
          - 'null'
        p50_ms:
          description: Median, ms.
          format: double
          type:
          - number
          - 'null'
        p99_ms:
          description: 99th percentile (nearest rank), ms.
          format: double
          type:
          - number
          - 'null'
      required:
      - count
      type: object
    Tolerances:
      additionalProperties: false
      description: Waypoint tolerances (the thesis's cota_xy and cota_θ).
      properties:
        theta_m:
          description: |-
            Radius inside which the reference heading is held at its last value, metres
            (thesis 0.10).
          exclusiveMinimum: 0
          format: double
          type: number
        xy_m:
          description: Radius inside which a route point counts as reached, metres (thesis 0.10).
          exclusiveMinimum: 0
          format: double
          type: number
      required:
      - xy_m
      - theta_m
      type: object
    Topology:
      description: How the formation's robots are linked (the thesis's CU and CB, §4.3).
      enum:
      - unidirectional
      - bidirectional
      type: string
    WaitReason:
      description: Why a queued task does not start yet. Shown to clients (`Display` gives the sentence).
      oneOf:
      - description: Named robots are in other formations.
        properties:
          kind:
            enum:
            - robots_busy
            type: string
          robots:
            description: The busy robots.
            items:
              format: int32
              minimum: 0
              type: integer
            type: array
        required:
        - robots
        - kind
        type: object
      - description: Named robots are offline or unknown to the fleet.
        properties:
          kind:
            enum:
            - robots_offline
            type: string
          robots:
            description: The offline robots.
            items:
              format: int32
              minimum: 0
              type: integer
            type: array
        required:
        - robots
        - kind
        type: object
      - description: Named robots are free but held for a task ahead in the queue.
        properties:
          kind:
            enum:
            - robots_held
            type: string
          robots:
            description: The held robots.
            items:
              format: int32
              minimum: 0
              type: integer
            type: array
          task:
            $ref: '#/components/schemas/u64'
            description: The task holding them.
        required:
        - robots
        - task
        - kind
        type: object
      - description: Fewer free robots than the count asks for.
        properties:
          free:
            description: Free robots not held for tasks ahead.
            minimum: 0
            type: integer
          kind:
            enum:
            - not_enough_free_robots
            type: string
          needed:
            description: Robots asked for.
            minimum: 0
            type: integer
        required:
        - needed
        - free
        - kind
        type: object
      - description: |-
          Enough robots are free, but no set of them can do the task with the other robots
          where they stand: a robot stands boxed in between them, or the others have no room
          off their way ([`crate::task::clearance::way_clearable`]).
        properties:
          kind:
            enum:
            - no_clear_way
            type: string
          needed:
            description: Robots asked for.
            minimum: 0
            type: integer
        required:
        - needed
        - kind
        type: object
      - description: The pickup or drop-off lies in a reserved route.
        properties:
          cells:
            description: The task's cells in that route, `[column, row]`.
            items:
              items:
                format: int32
                minimum: 0
                type: integer
              type: array
            type: array
          kind:
            enum:
            - cells_reserved
            type: string
          route:
            description: The route reserving them.
            format: int64
            minimum: 0
            type: integer
        required:
        - route
        - cells
        - kind
        type: object
      - description: The pickup or drop-off is also that of a task starting in the same pass.
        properties:
          cells:
            description: The shared cells, `[column, row]`.
            items:
              items:
                format: int32
                minimum: 0
                type: integer
              type: array
            type: array
          kind:
            enum:
            - cells_claimed
            type: string
          task:
            $ref: '#/components/schemas/u64'
            description: The starting task.
        required:
        - task
        - cells
        - kind
        type: object
      - description: |-
          The pickup or drop-off is also that of a task ahead in the queue, which waits: the
          cell is kept for it (first come, first served).
        properties:
          cells:
            description: The shared cells, `[column, row]`.
            items:
              items:
                format: int32
                minimum: 0
                type: integer
              type: array
            type: array
          kind:
            enum:
            - cells_held
            type: string
          task:
            $ref: '#/components/schemas/u64'
            description: The task ahead.
        required:
        - task
        - cells
        - kind
        type: object
      - description: |-
          The task could only reach its stops through the way a started task has still to
          drive, in a corridor where robots cannot pass ([`crate::task::ways`]).
        properties:
          kind:
            enum:
            - way_crossed
            type: string
          task:
            $ref: '#/components/schemas/u64'
            description: The started task.
        required:
        - task
        - kind
        type: object
      - description: Planning found no route that avoids the reserved cells (set by the runtime).
        properties:
          kind:
            enum:
            - no_free_route
            type: string
        required:
        - kind
        type: object
      - description: |-
          Robots or reservations hold the task: a started one makes no progress (state
          `blocked`), a queued one waits while robots in its way move aside.
        properties:
          kind:
            enum:
            - blocked
            type: string
          reason:
            description: The cause in the operator's words (`robot 1 at (0,3) stands on the route`).
            type: string
        required:
        - reason
        - kind
        type: object
    WheelsView:
      description: Left and right wheel speeds, rad/s.
      properties:
        left:
          description: Left wheel ω_l, rad/s.
          format: double
          type: number
        right:
          description: Right wheel ω_r, rad/s.
          format: double
          type: number
      required:
      - left
      - right
      type: object
    WsMessage:
      description: Every message the server sends on the telemetry WebSocket, tagged by `type`.
      oneOf:
      - allOf:
        - $ref: '#/components/schemas/Snapshot'
          description: |-
            The full state: the first message of every connection, and again whenever a new map
            is put in use (its routes were released with the old map).
        - properties:
            type:
              enum:
              - snapshot
              type: string
          required:
          - type
          type: object
        description: |-
          The full state: the first message of every connection, and again whenever a new map
          is put in use (its routes were released with the old map).
      - allOf:
        - $ref: '#/components/schemas/TelemetryFrame'
          description: Periodic telemetry (default 10 Hz).
        - properties:
            type:
              enum:
              - telemetry
              type: string
          required:
          - type
          type: object
        description: Periodic telemetry (default 10 Hz).
      - allOf:
        - $ref: '#/components/schemas/Event'
          description: A discrete event (started, waypoint reached, completed, fault …).
        - properties:
            type:
              enum:
              - event
              type: string
          required:
          - type
          type: object
        description: A discrete event (started, waypoint reached, completed, fault …).
      - description: 'The client was too slow: `skipped` messages of `stream` were not sent to it.'
        properties:
          skipped:
            description: How many messages were skipped.
            format: int64
            minimum: 0
            type: integer
          stream:
            $ref: '#/components/schemas/LaggedStream'
            description: Which stream skipped.
          type:
            enum:
            - lagged
            type: string
        required:
        - stream
        - skipped
        - type
        type: object
    u64:
      format: int64
      minimum: 0
      type: integer
info:
  description: Server-to-client messages on GET /api/v1/telemetry. The first message of every connection is a `snapshot`; then `telemetry` at the configured rate (default 10 Hz), `event` messages as they happen, and `lagged` when the client was too slow and frames or events were skipped. Clients send nothing.
  title: Convoy telemetry WebSocket
  version: 0.1.0
operations:
  receiveTelemetry:
    action: send
    channel:
      $ref: '#/channels/telemetry'
    messages:
    - $ref: '#/channels/telemetry/messages/snapshot'
    - $ref: '#/channels/telemetry/messages/telemetry'
    - $ref: '#/channels/telemetry/messages/event'
    - $ref: '#/channels/telemetry/messages/lagged'
    summary: The server sends these messages to every connected client.
servers:
  local:
    host: 127.0.0.1:8080
    pathname: /api/v1/telemetry
    protocol: ws
