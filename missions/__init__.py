"""botlab.missions: the example missions, shipped as package data (`botlab missions` lists
them, `botlab run NAME` runs one, `botlab init DIR` copies them to edit)."""
