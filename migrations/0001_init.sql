-- hydra-batch store, schema version 1: the network, the work queue, every string attempt, the runs.
-- Coordinates are JSON arrays [x0, y0, x1, y1, ...] whose numbers round-trip f64 exactly.

-- The job this store runs: as given, and with every parameter resolved (what resume uses).
CREATE TABLE job (
    id              INTEGER PRIMARY KEY CHECK (id = 1),
    name            TEXT NOT NULL,
    job_file        TEXT NOT NULL,
    resolved        TEXT NOT NULL,
    seed            INTEGER NOT NULL,
    created_at      TEXT NOT NULL,
    program_version TEXT NOT NULL
);

-- One row per init / run / resume.
CREATE TABLE runs (
    id              INTEGER PRIMARY KEY,
    command         TEXT NOT NULL,
    program_version TEXT NOT NULL,
    workers         INTEGER,
    host            TEXT NOT NULL,
    pid             INTEGER NOT NULL,
    started_at      TEXT NOT NULL,
    stopped_at      TEXT,
    -- budget | exhausted | interrupted | error; NULL while running or after a crash
    stop_reason     TEXT
);

-- The lease of the one runner allowed at a time.
CREATE TABLE lease (
    id         INTEGER PRIMARY KEY CHECK (id = 1),
    owner      TEXT NOT NULL,
    host       TEXT NOT NULL,
    pid        INTEGER NOT NULL,
    run        INTEGER NOT NULL REFERENCES runs(id),
    expires_at REAL NOT NULL
);

CREATE TABLE minima (
    id             INTEGER PRIMARY KEY,
    energy         REAL NOT NULL,
    coords         TEXT NOT NULL,
    label          TEXT NOT NULL CHECK (label IN ('jammed', 'floppy', 'unstable')),
    max_force      REAL NOT NULL,
    -- JSON array of the rattlers' disk indices
    rattlers       TEXT NOT NULL,
    n_rattlers     INTEGER NOT NULL,
    contacts       INTEGER NOT NULL,
    -- smallest eigenvalue of the Hessian with the rattlers deleted; NULL when floppy
    min_eigenvalue REAL,
    -- start | descent
    source         TEXT NOT NULL CHECK (source IN ('start', 'descent')),
    -- the minimum whose saddle led here first, and its breadth-first depth from the start
    parent         INTEGER REFERENCES minima(id),
    depth          INTEGER NOT NULL
);

CREATE TABLE saddles (
    id                  INTEGER PRIMARY KEY,
    energy              REAL NOT NULL,
    coords              TEXT NOT NULL,
    max_force           REAL NOT NULL,
    -- negative eigenvalues of the full Hessian at the refined saddle (1 for every stored saddle)
    hessian_index       INTEGER NOT NULL,
    negative_eigenvalue REAL NOT NULL,
    -- the count under the reference code's rule, at the unrefined climbing image (NULL if handed off)
    index_reference     INTEGER,
    rattlers            TEXT NOT NULL,
    n_rattlers          INTEGER NOT NULL,
    -- the minimum and string that found it
    minimum             INTEGER NOT NULL REFERENCES minima(id),
    string_index        INTEGER NOT NULL
);

CREATE TABLE edges (
    id                  INTEGER PRIMARY KEY,
    from_minimum        INTEGER NOT NULL REFERENCES minima(id),
    saddle              INTEGER NOT NULL UNIQUE REFERENCES saddles(id),
    to_minimum          INTEGER NOT NULL REFERENCES minima(id),
    -- E(saddle) - E(from_minimum) and E(saddle) - E(to_minimum)
    barrier_forward     REAL NOT NULL,
    barrier_backward    REAL NOT NULL,
    -- the descent on the near side returned to from_minimum (0: recorded, not enforced)
    near_is_start       INTEGER NOT NULL,
    far_converged       INTEGER NOT NULL,
    one_transition_cuts INTEGER NOT NULL,
    descent_iterations  INTEGER NOT NULL,
    descent_force_evals INTEGER NOT NULL,
    -- JSON: images from from_minimum over the saddle to to_minimum, and their energies
    path                TEXT NOT NULL,
    path_energies       TEXT NOT NULL
);

-- The to-explore list, in terms of claims: queued -> claimed (by a runner, with a lease) -> explored.
CREATE TABLE queue (
    minimum       INTEGER PRIMARY KEY REFERENCES minima(id),
    state         TEXT NOT NULL CHECK (state IN ('queued', 'claimed', 'explored')),
    claimed_by    TEXT,
    lease_expires REAL,
    explored_at   TEXT,
    run           INTEGER REFERENCES runs(id),
    seconds       REAL
);
CREATE INDEX queue_state ON queue(state, minimum);

-- Every climbing string, whatever its outcome.
CREATE TABLE string_attempts (
    minimum         INTEGER NOT NULL REFERENCES minima(id),
    string_index    INTEGER NOT NULL,
    seed            INTEGER NOT NULL,
    kick_disk       INTEGER NOT NULL,
    kick_theta      REAL NOT NULL,
    outcome         TEXT NOT NULL CHECK (outcome IN ('saddle', 'wrong_index', 'refine_failed',
                        'not_converged', 'truncated_to_nothing', 'left_box', 'non_finite')),
    iterations      INTEGER NOT NULL,
    force_evals     INTEGER NOT NULL,
    hessian_evals   INTEGER NOT NULL,
    truncations     INTEGER NOT NULL,
    seconds         REAL NOT NULL,
    index_reference INTEGER,
    hessian_index   INTEGER,
    stationary_energy REAL,
    -- the saddle it reached (new or already known), and whether it was new
    saddle          INTEGER REFERENCES saddles(id),
    new_saddle      INTEGER NOT NULL,
    PRIMARY KEY (minimum, string_index)
);
