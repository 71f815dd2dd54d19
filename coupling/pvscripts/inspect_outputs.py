"""pvpython inspect_outputs.py FILE... : what ParaView reads from each file, as one JSON object."""
import json
import os
import sys

from paraview import servermanager
from paraview.simple import OpenDataFile, UpdatePipeline


def arrays(attributes):
    out = {}
    for k in range(attributes.GetNumberOfArrays()):
        a = attributes.GetArray(k)
        if a is None:                                   # string arrays (field data)
            a = attributes.GetAbstractArray(k)
            out[a.GetName()] = {"components": a.GetNumberOfComponents(), "values": a.GetNumberOfTuples()}
            continue
        nc = a.GetNumberOfComponents()
        out[a.GetName()] = {
            "components": nc, "tuples": a.GetNumberOfTuples(),
            "names": [a.GetComponentName(c) for c in range(nc)] if nc > 1 else [],
            "range": [list(a.GetRange(c)) for c in range(nc)],
        }
    return out


def describe(path):
    reader = OpenDataFile(path)
    times = list(getattr(reader, "TimestepValues", []) or [])
    if times:
        UpdatePipeline(time=times[-1], proxy=reader)
    else:
        UpdatePipeline(proxy=reader)
    data = servermanager.Fetch(reader)
    fd = data.GetFieldData()
    field = {}
    for k in range(fd.GetNumberOfArrays()):
        a = fd.GetAbstractArray(k)
        field[a.GetName()] = [a.GetVariantValue(i).ToString() for i in range(a.GetNumberOfValues())]
    return {"points": data.GetNumberOfPoints(), "cells": data.GetNumberOfCells(), "timesteps": times,
            "point_arrays": arrays(data.GetPointData()), "cell_arrays": arrays(data.GetCellData()),
            "field": field}


if __name__ == "__main__":
    print(json.dumps({os.path.basename(p): describe(p) for p in sys.argv[1:]}))
    sys.stdout.flush()
    os._exit(0)
