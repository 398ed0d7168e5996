"""Deep RL: SB3 agents with the papers' settings, callbacks, and Planning for Policy Search."""
