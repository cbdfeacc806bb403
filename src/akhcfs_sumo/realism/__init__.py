"""How real is the simulation? The project's models replayed in the place of real followers (OpenACC data)."""
