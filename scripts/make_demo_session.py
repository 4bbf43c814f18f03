# Regenerates resources/demo from the HPatches v_dogman pair in ../shared/data (run from the repo root).
import json

import cv2
import numpy as np

d='../shared/data/hpatches_v_dogman/'
H=np.loadtxt(d+'H_1_4'); Hi=np.linalg.inv(H)
def hp(H,p):
    q=np.c_[p,np.ones(len(p))]@H.T; return q[:,:2]/q[:,2:]
# segments picked on the moving photo (4.ppm) with LSD and checked against 1.ppm; the reference
# endpoints are where the published HPatches homography puts them
moving=[((209,8),(362,74)),((304,146),(302,259)),((527,281),(529,227)),((565,221),(566,168)),
        ((427,424),(427,478)),((497,134),(536,151)),((571,38),(610,75)),((334,427),(313,373)),
        ((211,257),(254,299)),((470,261),(469,307)),((590,81),(589,123)),((101,279),(54,269)),
        ((375,452),(324,476)),((182,332),(144,303)),((181,220),(211,254)),((433,477),(433,442)),((50,418),(18,423)),((220,385),(187,390)),((108,241),(138,225)),
        ((218,29),(214,252)),((140,396),(19,423)),((189,362),(99,334)),((383,447),(324,474)),((526,219),(525,305))]
lines=[]
for k,(a,b) in enumerate(moving):
    ra,rb=hp(Hi,np.array([a,b],float))
    lines.append({"id":k+1,"kind":"flexible","moving":[list(map(float,a)),list(map(float,b))],
                  "reference":[[round(float(ra[0]),2),round(float(ra[1]),2)],[round(float(rb[0]),2),round(float(rb[1]),2)]],"enabled":True})
sess={"format":"rephoto-session","version":1,
      "reference":{"path":"dogman_front.png"},"moving":{"path":"dogman_angle.png"},
      "lines":lines,"points":[],
      "method":{"name":"aaap","alpha":1.0,"beta":0.001,"cells":60,"samples_per_cell":1.0,"border":"free"},
      "view":{}}
open('resources/demo/demo.rephoto.json','w').write(json.dumps(sess,indent=2)+"\n")
for src,dst in (("1.ppm","dogman_front.png"),("4.ppm","dogman_angle.png")):
    img=cv2.imread(d+src)
    if img is None:
        raise SystemExit(f"cannot read {d+src}")
    cv2.imwrite('resources/demo/'+dst, img, [cv2.IMWRITE_PNG_COMPRESSION,9])
