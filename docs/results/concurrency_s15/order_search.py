import itertools
P=7.0; D=7.0
meets_raw = """plug pick|L3 place1;plug pick|L3 place2;plug pick|L2 pick;plug pick|L2 place0;plug pick|L2 place1;plug pick|L2 place2;plug pick|L1 pick;plug pick|L1 place0;plug pick|L1 place1;plug pick|L1 place2;plug place0|L3 place0;plug place0|L2 place0;plug place0|L1 place0;busbar pick|L3 pick;busbar pick|L3 place0;busbar pick|L2 pick;busbar pick|L2 place0;busbar pick|L1 pick;busbar pick|L1 place0;cable pick|L3 pick;cable pick|L3 place0;cable pick|L3 place1;cable pick|L2 pick;cable pick|L2 place0;cable pick|L2 place1;cable pick|L1 pick;cable pick|L1 place0;cable pick|L1 place1;cable place0|L1 pick"""
M=set()
for pr in meets_raw.split(';'):
    a,b=pr.split('|'); M.add((a,b)); M.add((b,a))
# assume plug pick meets L3 pick, place0 too (truncated output)
for x in ["L3 pick","L3 place0"]: M.add(("plug pick",x)); M.add((x,"plug pick"))
import sys
if len(sys.argv)>1:
    for a,b in [("busbar pick","L3 pick"),("busbar pick","L3 place0"),("busbar pick","L2 place0"),("busbar pick","L1 place0"),("plug pick","L1 place2"),("plug pick","L2 place2"),("plug pick","L3 place2"),("cable pick","L1 place1"),("cable pick","L2 place1"),("cable pick","L3 place1"),("cable place0","L1 pick")]:
        M.discard((a,b)); M.discard((b,a))
def meets(a,b):
    a2=a.replace("place1","place0").replace("place2","place0") if a.startswith(("plug","cable","busbar")) else a
    b2=b.replace("place1","place0").replace("place2","place0") if b.startswith(("plug","cable","busbar")) else b
    return (a2,b2) in M
deps={"busbar":{"L1","L2"}}
def sim(o1,o2):
    orders={"r1":list(o1),"r2":list(o2)}
    st={r:{"i":0,"phase":None,"t_end":0.0,"task":None,"reg":None} for r in orders}
    done={}; slot=[0]; t=0.0; held={}
    r2slot={}
    while True:
        progressed=True
        while progressed:
            progressed=False
            for r in orders:
                s=st[r]
                if s["phase"] is not None and s["t_end"]<=t+1e-9:
                    if s["phase"]=="pick":
                        s["phase"]="wantplace"; held.pop(r,None)
                    elif s["phase"]=="place":
                        done[s["task"]]=t; held.pop(r,None); s["phase"]=None; s["i"]+=1
                    progressed=True
                if s["phase"] is None and s["i"]<len(orders[r]):
                    task=orders[r][s["i"]]
                    if all(d in done for d in deps.get(task,())):
                        reg=f"{task} pick"
                        if not any(meets(reg,h) for rr,h in held.items() if rr!=r):
                            s["phase"]="pick"; s["task"]=task; s["t_end"]=t+P; held[r]=reg; progressed=True
                if s["phase"]=="wantplace":
                    task=s["task"]
                    if r=="r2":
                        k=r2slot.setdefault(task,len(r2slot)); reg=f"{task} place{k}"
                    else: reg=f"{task} place0"
                    if not any(meets(reg,h) for rr,h in held.items() if rr!=r):
                        s["phase"]="place"; s["t_end"]=t+D; held[r]=reg; progressed=True
        if all(st[r]["i"]>=len(orders[r]) for r in orders): return t
        nxt=[st[r]["t_end"] for r in orders if st[r]["phase"] in ("pick","place") and st[r]["t_end"]>t+1e-9]
        if not nxt: return float('inf')
        t=min(nxt)
res=[]
for o1 in itertools.permutations(["plug","cable","busbar"]):
    for o2 in itertools.permutations(["L1","L2","L3"]):
        res.append((sim(o1,o2),o1,o2))
res.sort()
for r in res[:8]: print(r)
print("current", sim(("plug","cable","busbar"),("L2","L1","L3")))
