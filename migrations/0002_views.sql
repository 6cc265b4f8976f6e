-- Schema version 2: log10 energies stored (SQLite's math functions are not in every build) and
-- views for the questions asked most often.

ALTER TABLE minima ADD COLUMN log10_energy REAL;
ALTER TABLE saddles ADD COLUMN log10_energy REAL;
ALTER TABLE edges ADD COLUMN log10_barrier_forward REAL;
ALTER TABLE edges ADD COLUMN log10_barrier_backward REAL;

-- Each transition with both barriers and the energies around it.
CREATE VIEW barriers AS
SELECT e.id AS edge, e.from_minimum, e.saddle, e.to_minimum,
       mf.energy AS from_energy, s.energy AS saddle_energy, mt.energy AS to_energy,
       e.barrier_forward, e.barrier_backward,
       e.log10_barrier_forward, e.log10_barrier_backward,
       mf.log10_energy AS log10_from_energy, mt.log10_energy AS log10_to_energy,
       e.from_minimum = e.to_minimum AS self_loop
FROM edges e
JOIN minima mf ON mf.id = e.from_minimum
JOIN minima mt ON mt.id = e.to_minimum
JOIN saddles s ON s.id = e.saddle;

-- Degree of each minimum in the network (a self-loop counts twice).
CREATE VIEW minimum_degree AS
SELECT m.id AS minimum, m.label, m.energy,
       (SELECT COUNT(*) FROM edges e WHERE e.from_minimum = m.id)
     + (SELECT COUNT(*) FROM edges e WHERE e.to_minimum = m.id) AS degree
FROM minima m;

-- Breadth-first depth of each minimum from the start (the depth at which it was first found),
-- with its exploration state.
CREATE VIEW minimum_depth AS
SELECT m.id AS minimum, m.depth, m.parent, m.label, m.energy, m.log10_energy,
       COALESCE(q.state, 'not_queued') AS state
FROM minima m LEFT JOIN queue q ON q.minimum = m.id;

-- Outcomes of the string attempts, per minimum.
CREATE VIEW outcomes AS
SELECT minimum, outcome, COUNT(*) AS strings, SUM(force_evals) AS force_evals
FROM string_attempts GROUP BY minimum, outcome;
