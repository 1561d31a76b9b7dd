-- The central store, version 3: a station of the network is either an instrument's record or
-- a simulation's.
--
-- A station's database is either the station's own or a simulation's (station schema 7).
-- Observations of the simulated instrument must never enter the network's record under a
-- real station's code, so the centre registers the stations that simulations sync into as
-- such (`difluxd central add-station --simulated`), and a sync refuses a database whose
-- purpose is not its station's. Stations registered before this version are real stations.
ALTER TABLE stations ADD COLUMN simulated boolean NOT NULL DEFAULT false;
