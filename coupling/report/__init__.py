"""What insitu shows and writes: output folders (:mod:`.folder`), JSON (:mod:`.files`), VTK for ParaView
(:mod:`.vtk`), PNG figures (:mod:`.plots`), progress bars (:mod:`.progress`) and screen summaries
(:mod:`.summary`)."""
