-- Schema version 3: random sampling (model.md section 6). Each minimum drawn from a uniformly
-- random start is a start of its own (source 'start', depth 0) and keeps its draw index here;
-- NULL for minima of a hydra run and for minima reached by descents.
ALTER TABLE minima ADD COLUMN sample INTEGER;
